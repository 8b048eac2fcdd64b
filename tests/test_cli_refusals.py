"""Refusals of the command line: every bad option or unusable run folder fails with one
line naming what to change, before anything is compiled, and leaves no folder behind."""

import json
import os

import jax.monitoring
import numpy as np
import pytest
from helpers import one_error_line

from nanogel_jax import io
from nanogel_jax.cli import build_parser, main
from nanogel_jax.cli_core import model_and_params, vars_for_manifest

TINY = ["--rows", "2", "--cols", "3", "--n-equilibrate", "0", "--no-progress"]
SCENES = {
    "stretch": ["stretch", *TINY, "--P", "0.8", "--seeds", "1"],
    "creep": ["creep", *TINY, "--stress", "0.05", "--seeds", "1"],
    "weibull": ["weibull", *TINY, "--stress", "0.05", "--seeds", "1"],
    "rate-sweep": ["rate-sweep", *TINY, "--P", "0.8", "--speed", "1e-2", "--seeds", "1"],
}


class Compiled(RuntimeError):
    """Something was traced or compiled where a refusal had to come first."""


@pytest.fixture(autouse=True)
def no_compile():
    """Fail a test of this file at once if anything is traced or compiled (a refusal
    comes before; raising stops a run that should have been refused)."""

    # jax-md's modules evaluate a few jnp constants when imported: import them first, so
    # what is watched is the command itself
    from nanogel_jax import jaxmd  # noqa: F401

    def listener(event, duration, **kwargs):
        if event.startswith("/jax/core/compile"):
            raise Compiled(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    yield
    jax.monitoring.unregister_event_duration_listener(listener)



def _contents(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# --- 1. a run folder is trusted only through its manifest ------------------------------


@pytest.mark.parametrize("resume", [False, True])
def test_folder_with_parts_but_no_manifest_is_refused(tmp_path, capsys, resume):
    out = tmp_path / "run"
    io.save_part(out, "P0.8", {"fracture_strain": np.array([0.1])})  # another run's part
    before = _contents(out)
    argv = [*SCENES["stretch"], "--out", str(out)] + (["--resume"] if resume else [])
    assert main(argv) == 2
    one_error_line(capsys, str(out), "no run manifest", "choose another --out")
    assert _contents(out) == before and not (out / io.MANIFEST).exists()


def test_empty_folder_is_a_fresh_run_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    assert io.open_run_folder(out, "stretch", {"x": 1}) == out
    assert io.read_manifest(out)["options"] == {"x": 1}


@pytest.mark.parametrize("damage", ["empty", "truncated", "not_npz"])
def test_damaged_part_names_the_file_and_says_to_delete_it(tmp_path, capsys, damage):
    argv = [*SCENES["stretch"], "--out", str(tmp_path / "run")]
    out = io.open_run_folder(tmp_path / "run", "stretch",
                             vars_for_manifest(build_parser().parse_args(argv)))
    part = io.save_part(out, "P0.8", {"fracture_strain": np.arange(100.0)})
    data = part.read_bytes()
    part.write_bytes({"empty": b"", "truncated": data[: len(data) // 2],
                      "not_npz": b"not an npz file"}[damage])
    with pytest.raises(io.RunFolderError, match="delete that file"):
        io.load_part(out, "P0.8")
    assert main([*argv, "--resume"]) == 2
    one_error_line(capsys, str(part), "damaged", "delete that file", "--resume")


# --- 2, 3. every option is checked before the run folder exists ------------------------


BAD = [
    (["--n-equilibrate=-5"], ["--n-equilibrate", ">= 0"]),
    (["--cols", "1"], ["cols must be >= 2", "cannot fracture"]),
    (["--skin", "inf"], ["--skin", "finite"]),
    (["--skin", "-0.1"], ["--skin", ">= 0"]),
    (["--row-gap", "inf"], ["--row-gap", "finite"]),
    (["--row-gap", "0"], ["--row-gap", "> 0"]),
    (["--kappa_inter", "0"], ["kappa_inter", "(0, inf)"]),
    (["--dt", "5"], ["--dt 5", "stability limit", "rk4"]),
    (["--integrator", "euler", "--dt", "0.2"], ["--dt 0.2", "stability limit", "euler"]),
    (["--kappa", "10", "--dt", "0.05"], ["--dt 0.05", "stability limit", "--kappa 10"]),
    (["--r_cut", "inf"], ["r_cut", "outside its allowed range"]),
    (["--mobility", "0"], ["mobility", "outside its allowed range"]),
    (["--U0_stable", "-100"], ["U0_stable", "[0, inf)"]),
    (["--draw-substeps", "0"], ["draw_substeps", "[1, 64]"]),
]
STRETCH_BAD = [
    (["--record-strain", "0.1", "--max-strain", "0.05"], ["--record-strain", "--max-strain"]),
    (["--confirm-strain", "1.0", "--max-strain", "0.05"], ["--confirm-strain", "--max-strain"]),
    (["--confirm-strain", "0.05", "--max-strain", "0.05"], ["--confirm-strain",
                                                              "--max-strain"]),
    (["--max-strain", "inf"], ["--max-strain", "finite"]),
    (["--record-strain", "nan"], ["--record-strain", "finite"]),
    (["--preset", "fast", "--dt", "0.05"], ["--preset fast", "--dt 0.02", "leave"]),
    (["--preset", "faster", "--dt", "0.05"], ["--preset faster", "--dt 0.04", "leave"]),
    (["--preset", "fast", "--integrator", "heun"], ["--preset fast", "--integrator euler"]),
]


CASES = ([(c, bad, words) for c in sorted(SCENES) for bad, words in BAD]
         + [(c, bad, words) for c in ("stretch", "rate-sweep") for bad, words in STRETCH_BAD])


@pytest.mark.parametrize("command, bad, words", CASES,
                         ids=[f"{c} {' '.join(b)}" for c, b, _ in CASES])
def test_bad_options_are_refused_before_the_run_folder(tmp_path, capsys, command, bad, words):
    out = tmp_path / "run"
    assert main([*SCENES[command], *bad, "--out", str(out)]) == 2
    one_error_line(capsys, *words)
    assert not out.exists()


@pytest.mark.parametrize("argv, words", [
    (["demo", "--rows", "2", "--cols", "3", "--steps", "0"], ["--steps", ">= 1"]),
    (["demo", "--rows", "2", "--cols", "3", "--skin", "inf"], ["--skin", "finite"]),
    (["draw", "--rows", "2", "--cols", "3", "--kappa_inter", "0"], ["kappa_inter", "(0, inf)"]),
    (["draw", "--rows", "2", "--cols", "3", "--kappa", "-1"], ["kappa", "outside"]),
    (["preparation", *TINY, "--n-equilibrate=-1"], ["--n-equilibrate", ">= 0"]),
    (["tune", "--target", "no/such/target.npy"], ["--target no/such/target.npy",
                                                  "no such file"]),
])
def test_other_commands_refuse_before_the_run_folder(tmp_path, capsys, argv, words):
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 2
    one_error_line(capsys, *words)
    assert not out.exists()


@pytest.mark.parametrize("content, words", [
    (b"not numbers", ["cannot be read"]),
    (b"0.1 0.2 0.3", ["must hold 10 finite stresses", "got 3 values"]),
    (b"0.1 " * 9 + b"nan", ["must hold 10 finite stresses", "some not finite"]),
])
def test_tune_target_that_is_no_curve_is_refused(tmp_path, capsys, content, words):
    target = tmp_path / "target.txt"
    target.write_bytes(content)
    out = tmp_path / "run"
    assert main(["tune", "--rows", "2", "--cols", "3", "--steps", "100", "--record-every",
                 "10", "--target", str(target), "--out", str(out)]) == 2
    one_error_line(capsys, f"--target {target}", *words)
    assert not out.exists()


@pytest.mark.parametrize("fmt, package", [("extxyz", "ase"), ("gsd", "gsd")])
def test_trajectory_without_its_writer_is_refused_before_the_run_folder(tmp_path, capsys,
                                                                        monkeypatch, fmt,
                                                                        package):
    import sys

    monkeypatch.setitem(sys.modules, package, None)  # import raises ImportError
    out = tmp_path / "run"
    assert main([*SCENES["stretch"], "--trajectory", "--trajectory-format", fmt,
                 "--out", str(out)]) == 2
    one_error_line(capsys, f"--trajectory-format {fmt}", package, "nanogel_jax[files]")
    assert not out.exists()


def test_defaults_and_the_largest_stable_dt_pass():
    parse = build_parser().parse_args
    for argv in (SCENES["stretch"], [*SCENES["stretch"], "--dt", "0.2"],
                 [*SCENES["creep"], "--integrator", "euler", "--dt", "0.15"]):
        model_and_params(parse(argv))


# --- 4. --r_cut is the cut-off of the topology too --------------------------------------


def test_r_cut_sets_the_initial_bonds_too():
    from nanogel_jax.lattice import initial_bonds

    parse = build_parser().parse_args
    default, _ = model_and_params(parse(["demo", "--rows", "2", "--cols", "3"]))
    model, params = model_and_params(parse(["demo", "--rows", "2", "--cols", "3",
                                            "--r_cut", "2.5"]))
    assert model.topology.r_cut == float(params.r_cut) == 2.5
    assert default.topology.r_cut == 2.0
    assert len(initial_bonds(model.topology, 0)) > len(initial_bonds(default.topology, 0))
    # the incident lists hold every candidate pair within r_cut + skin of the wider cut-off
    pairs = model.topology.candidate_pairs(model.r_keep)
    assert np.bincount(pairs.ravel()).max() <= model.incident_capacity
    assert default.incident_capacity == 8


def test_a_sample_too_large_for_memory_is_refused_with_the_size_it_needs(tmp_path, capsys,
                                                                      monkeypatch):
    """`--rows 10000`: refused from the counted candidate pairs before any pair is
    listed (the all-distances search once asked for 5 TiB here), naming the size."""
    from nanogel_jax import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 8 * 2**30)
    out = tmp_path / "run"
    argv = ["stretch", "--rows", "10000", "--cols", "10", "--seeds", "1", "--out", str(out)]
    assert main(argv) == 2
    line = one_error_line(capsys, "a 10000x10 sample", "candidate pairs", "100000 units",
                           "GiB of memory", "8 GiB available")
    assert float(line.split("about ")[-1].split(" GiB")[0]) > 8
    assert not out.exists()


# --- 5. unusable --out: one line, no traceback ------------------------------------------


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    for extra in ([], ["--resume"]):
        assert main([*SCENES["stretch"], "--out", str(f), *extra]) == 2
        one_error_line(capsys, str(f), "is a file")
    assert f.read_text() == "x"


def test_out_under_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main([*SCENES["stretch"], "--out", str(f / "run")]) == 2
    one_error_line(capsys, "cannot create run folder", str(f / "run"))


def test_out_that_cannot_be_created(tmp_path, capsys, monkeypatch):
    def refuse(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(io.Path, "mkdir", refuse)
    out = tmp_path / "ro" / "run"
    assert main([*SCENES["stretch"], "--out", str(out)]) == 2
    one_error_line(capsys, "cannot create run folder", str(out), "Permission denied")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        assert main([*SCENES["stretch"], "--out", str(ro / "run")]) == 2
        one_error_line(capsys, "cannot create run folder", str(ro / "run"))
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", ""])
def test_corrupt_manifest_names_the_file(tmp_path, capsys, text):
    out = tmp_path / "run"
    out.mkdir()
    (out / io.MANIFEST).write_text(text)
    assert main([*SCENES["stretch"], "--out", str(out), "--resume"]) == 2
    one_error_line(capsys, str(out / io.MANIFEST))
    assert (out / io.MANIFEST).read_text() == text


def test_manifest_round_trip_is_plain_json(tmp_path):
    out = io.open_run_folder(tmp_path / "run", "creep", {"seeds": 2})
    assert json.loads((out / io.MANIFEST).read_text())["command"] == "creep"
    assert io.open_run_folder(out, "creep", {"seeds": 2}, resume=True) == out


def test_a_manifest_with_a_retired_option_at_its_old_value_still_resumes(tmp_path):
    """Manifests of earlier versions recorded ``speed: 0.0`` for every command; a creep
    run folder holding it resumes and repeats by --config, while another value of an
    option the command no longer has is refused."""
    from nanogel_jax.cli import _subcommands, build_parser
    from nanogel_jax.config import expand

    out = io.open_run_folder(tmp_path / "run", "creep", {"seeds": 2, "speed": 0.0})
    assert io.open_run_folder(out, "creep", {"seeds": 2}, resume=True) == out
    words = expand(["--config", str(out / io.MANIFEST)], _subcommands(build_parser("creep")))
    assert "--speed" not in words and words[0] == "creep"
    other = io.open_run_folder(tmp_path / "other", "creep", {"seeds": 2, "speed": 1e-3})
    with pytest.raises(io.RunFolderError, match="different options"):
        io.open_run_folder(other, "creep", {"seeds": 2}, resume=True)


def test_a_manifest_written_before_an_added_option_resumes_at_its_old_value(tmp_path):
    """A run folder written before ``--prepare-with`` existed ran as ``default`` does: it
    resumes under that value and is refused under another."""
    out = io.open_run_folder(tmp_path / "run", "weibull", {"seeds": 2})
    assert io.open_run_folder(out, "weibull", {"seeds": 2, "prepare_with": "default"},
                              resume=True) == out
    with pytest.raises(io.RunFolderError, match=r"different options \(prepare_with\)"):
        io.open_run_folder(out, "weibull", {"seeds": 2, "prepare_with": "preset"},
                           resume=True)
