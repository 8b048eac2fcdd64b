"""The scene commands: bad options fail with one line and write nothing; --resume."""

import json

import pytest
from helpers import one_error_line

from nanogel_jax import io
from nanogel_jax.cli import main

TINY = ["--rows", "2", "--cols", "3", "--n-equilibrate", "50", "--no-progress"]
WEIBULL = ["weibull", *TINY, "--P", "1.0", "--stress", "0.004", "--stress", "0.03",
           "--seeds", "2", "--horizon", "400", "--check-every", "200"]



def test_unknown_scene_fails(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-scene"])
    assert exc.value.code != 0
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["weibull", "--stress", "-0.01"], ["stress", "outside its allowed range"]),
    (["stretch", "--seeds", "0"], ["--seeds", ">= 1"]),
    (["rate-sweep", "--speed", "0"], ["--speed", "> 0"]),
])
def test_bad_options_fail_with_one_line_and_write_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "run"
    assert main([*argv, *TINY, "--out", str(out)]) == 2
    one_error_line(capsys, *words)
    assert not out.exists()


def test_resume_folder_of_another_command_fails(tmp_path, capsys):
    out = tmp_path / "run"
    io.open_run_folder(out, "creep", {"x": 1})
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["stretch", *TINY, "--out", str(out), "--resume"]) == 2
    one_error_line(capsys, "belongs to command 'creep'", "'stretch'")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _numbers(folder):
    r = json.loads((folder / io.RESULT).read_text())
    return {k: r[k] for k in ("per_P", "sigma", "seeds", "sigma_b_of_P")}


def test_resume_after_a_kill_gives_identical_numbers(tmp_path, monkeypatch):
    whole = tmp_path / "whole"
    assert main([*WEIBULL, "--out", str(whole)]) == 0

    cut = tmp_path / "cut"
    real = io.save_part
    calls = []

    def dies_after_first(*a, **k):
        if calls:
            raise KeyboardInterrupt  # the sweep is killed while computing its second part
        calls.append(a)
        return real(*a, **k)

    # through a batch of 2 rows: the first two realisations are written before the
    # next two run (the numbers do not depend on the batch size)
    monkeypatch.setattr(io, "save_part", dies_after_first)
    assert main([*WEIBULL, "--batch-size", "2", "--out", str(cut)]) == 130
    assert len(list((cut / io.PARTS).iterdir())) == 1 and not (cut / io.RESULT).exists()
    monkeypatch.setattr(io, "save_part", real)
    assert main([*WEIBULL, "--batch-size", "2", "--out", str(cut), "--resume"]) == 0
    assert _numbers(cut) == _numbers(whole)
    assert (cut / "weibull.png").exists()


STRETCH = ["stretch", "--rows", "2", "--cols", "3", "--n-equilibrate", "0", "--no-progress",
           "--P", "1.0", "--seeds", "2", "--record-strain", "0.005", "--max-strain", "0.3"]


@pytest.mark.slow
def test_stretch_in_bond_units_is_the_intra_stretch_at_the_converted_speed(tmp_path):
    """--units bond --speed V pulls at V kappa_inter/kappa d/tau and reports stresses in
    kappa_bond = kappa_inter: kappa/kappa_inter = 6 times the intra numbers."""
    import numpy as np

    from nanogel_jax import Params

    r = Params().kappa_inter / Params().kappa
    V = 0.3
    bond, intra = tmp_path / "bond", tmp_path / "intra"
    assert main([*STRETCH, "--units", "bond", "--speed", str(V), "--trajectory", "--out",
                 str(bond)]) == 0
    assert main([*STRETCH, "--units", "intra", "--speed", repr(V * r), "--trajectory",
                 "--trajectory-format", "gsd", "--movie", "--out", str(intra)]) == 0
    b, i = (json.loads((f / io.RESULT).read_text()) for f in (bond, intra))
    assert b["units"] == "bond" and i["units"] == "intra"
    assert b["unit_labels"]["stress"] == "kappa_bond" and "kappa_bond" in b["stress_normalisation"]
    assert b["unit_factors_to_model"] == {"speed": r, "stress": r, "time": 1 / r}
    assert b["speed"] == V and b["params"]["speed"] == i["params"]["speed"] == V * r
    pb, pi = b["per_P"]["1"], i["per_P"]["1"]
    assert pb["fracture_strain"] == pi["fracture_strain"]
    assert all(e is not None for e in pb["fracture_strain"])
    for key in ("stress_mean", "stress_std", "drag_stress_mean", "peak_stress", "drag_at_peak"):
        np.testing.assert_allclose(pb[key], np.asarray(pi[key]) / r, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(pb["P_of_strain"], pi["P_of_strain"])
    # a pull this fast is drag-dominated: both readings say so alike in result.json
    assert b["warnings"]["1"] and b["warnings"] == i["warnings"]
    # --trajectory (extended XYZ in the bond run, GSD and a movie in the intra run)
    # changes no number and writes the first seed's frames
    import ase.io
    import gsd.hoomd
    from PIL import Image

    frames = ase.io.read(bond / "trajectory_P1.extxyz", index=":")
    assert not (intra / "trajectory_P1.extxyz").exists() and len(frames) >= 2
    strains = [f.info["strain"] for f in frames]
    assert strains[0] == 0 and np.all(np.diff(strains) > 0) and len(frames[0]) == 6 * 7
    with gsd.hoomd.open(intra / "trajectory_P1.gsd") as t:
        assert len(t) == len(frames) and t[0].particles.N == 6 * 7
        np.testing.assert_allclose([f.log["nanogel/strain"][0] for f in t], strains)
    with Image.open(intra / "movie_P1.gif") as movie:
        assert movie.n_frames == len(frames)
    assert not (bond / "movie_P1.gif").exists()


def test_manifest_leaves_out_implicit_options_so_older_folders_resume(tmp_path, capsys):
    """A manifest without --units / --chemistry is a run in the intra units with every pair
    free to form: only those values resume it."""
    from nanogel_jax.cli import build_parser
    from nanogel_jax.cli_core import IMPLICIT_OPTIONS, vars_for_manifest

    parse = build_parser().parse_args
    older = vars_for_manifest(parse(["stretch", *TINY, "--chemistry", "any", "--units",
                                     "intra"]))
    assert not set(IMPLICIT_OPTIONS) & set(older)
    new = vars_for_manifest(parse(["stretch", *TINY]))
    assert new["units"] == "bond" and new["chemistry"] == "pair"
    out = tmp_path / "run"
    io.open_run_folder(out, "stretch", older)
    assert main(["stretch", *TINY, "--out", str(out), "--resume"]) == 2
    one_error_line(capsys, "different options (chemistry, units)")


def test_a_killed_stretch_resumes_from_its_last_chunk_with_the_same_numbers(tmp_path,
                                                                          monkeypatch):
    """The pull is checkpointed after every chunk: killed after its second chunk and
    resumed, its numbers and its trajectory are those of the uninterrupted pull."""
    import ase.io

    from nanogel_jax.scenes import stretch

    argv = [*STRETCH, "--speed", "0.2", "--frame-every", "3", "--trajectory"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*argv, "--out", str(whole)]) == 0
    real, calls = stretch.save_checkpoint, []

    def dies_after_second(*a, **k):
        real(*a, **k)
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(stretch, "save_checkpoint", dies_after_second)
    assert main([*argv, "--out", str(cut)]) == 130
    assert (cut / "checkpoint_P1.npz").exists() and not (cut / io.RESULT).exists()
    monkeypatch.setattr(stretch, "save_checkpoint", real)
    assert main([*argv, "--out", str(cut), "--resume"]) == 0
    a, b = (json.loads((x / io.RESULT).read_text())["per_P"] for x in (whole, cut))
    assert a == b
    assert not list(cut.glob("checkpoint_*"))
    frames = [ase.io.read(x / "trajectory_P1.extxyz", index=":") for x in (whole, cut)]
    assert len(frames[0]) == len(frames[1]) > 3
    for f, g in zip(*frames, strict=True):
        assert (f.positions == g.positions).all()


@pytest.mark.slow  # 30-60 s on 2 cores
def test_stretch_of_two_P_in_one_batch_gives_the_numbers_of_a_batch_per_P(tmp_path):
    """The P values of a stretch share one batch; pulled one P per batch
    (--batch-size = --seeds, or a --memory-budget that holds one P's seeds) every
    realisation's numbers are the same, bit for bit."""
    argv = [*STRETCH[:8], "--P", "0.8", "--P", "1.0", "--seeds", "2", "--record-strain", "0.01",
            "--max-strain", "0.3", "--speed", "0.2"]
    one, per_P, memory = tmp_path / "one", tmp_path / "per_P", tmp_path / "memory"
    assert main([*argv, "--out", str(one)]) == 0
    assert main([*argv, "--batch-size", "2", "--out", str(per_P)]) == 0
    budget = str(int(3.5 * _realisation_bytes()))  # 3 fit: one P's 2 seeds per batch
    assert main([*argv, "--memory-budget", budget, "--out", str(memory)]) == 0
    assert sorted(p.name for p in (one / io.PARTS).iterdir()) == ["P0.8_1.npz"]
    for cut in (per_P, memory):
        assert sorted(p.name for p in (cut / io.PARTS).iterdir()) == ["P0.8.npz", "P1.npz"]
    a = json.loads((one / io.RESULT).read_text())["per_P"]
    for cut in (per_P, memory):
        b = json.loads((cut / io.RESULT).read_text())["per_P"]
        for P in ("0.8", "1"):
            for key in ("fracture_strain", "peak_stress", "drag_at_peak", "n_fractured"):
                assert a[P][key] == b[P][key], (cut.name, P, key)


@pytest.mark.slow  # 25-50 s on 2 cores
def test_fast_preset_pulls_with_euler_from_the_default_preparation(tmp_path):
    """--preset fast: the pull runs explicit Euler at dt = 0.02, the preparation RK4 at
    dt = 0.01, so the pull starts from the very network a default pull of the seed starts
    from (identical record strains and P) and result.json names the preset and its validation."""
    import numpy as np

    argv = ["stretch", *TINY, "--P", "0.8", "--seeds", "2", "--record-strain", "0.01",
            "--max-strain", "0.05"]
    fast, ref, euler = tmp_path / "fast", tmp_path / "ref", tmp_path / "euler"
    assert main([*argv, "--preset", "fast", "--out", str(fast)]) == 0
    assert main([*argv, "--out", str(ref)]) == 0
    assert main([*argv, "--integrator", "euler", "--dt", "0.02", "--out", str(euler)]) == 0
    f, r, e = (json.loads((x / io.RESULT).read_text()) for x in (fast, ref, euler))
    assert f["params"]["dt"] == e["params"]["dt"] == 0.02 and r["params"]["dt"] == 0.01
    assert f["preset"]["name"] == "fast" and "validation" in f["preset"]
    assert "preset" not in r and "preset" not in e
    with np.load(fast / "result.npz") as a, np.load(ref / "result.npz") as b, \
            np.load(euler / "result.npz") as c:
        # the record strains depend on the prepared positions of the clamped edges: equal
        # in the two pulls from one preparation; preparing with Euler at dt = 0.02 (2x the
        # equilibration time) gives another sample
        np.testing.assert_array_equal(a["P0.8_strain"], b["P0.8_strain"])
        np.testing.assert_array_equal(a["P0.8_P_of_strain"], b["P0.8_P_of_strain"])
        assert not np.allclose(c["P0.8_strain"], b["P0.8_strain"])
        # and the pull itself differs from the default's
        assert not np.array_equal(a["P0.8_stress_mean"], b["P0.8_stress_mean"])


def test_every_command_logs_into_its_run_folder(tmp_path, capsys):
    """log.txt: one entry per command run in the folder, with the command line, what it
    printed, the exit status and the wall time; a resumed run appends."""
    out = tmp_path / "run"
    argv = ["draw", "--rows", "2", "--cols", "3", "--unprepared", "--out", str(out)]
    assert main(argv) == 0
    assert main(argv) == 0  # draw reopens its folder (same options)
    log = (out / io.LOG).read_text()
    entries = [e for e in log.split("## ") if e.strip()]
    assert len(entries) == 2, log
    assert f"nanogel {' '.join(argv)}" in entries[0]
    assert "wrote" in entries[0] and "sample_seed0.png" in entries[0]
    assert all("exit 0, wall time" in e for e in entries)
    assert io.OPENED is None  # outside a command line nothing is collected
    io.open_run_folder(tmp_path / "library", "draw", {})  # library use: no list grows
    assert io.OPENED is None


def test_overwrite_clears_only_what_runs_write(tmp_path, capsys):
    """--overwrite starts a run folder again (its old parts gone), also one with parts but
    no manifest; it refuses a folder holding anything else, and --resume with it."""
    argv = ["preparation", "--rows", "2", "--cols", "3", "--n-equilibrate", "0",
            "--seeds", "1", "--no-progress"]
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 0
    (out / io.PARTS).mkdir(exist_ok=True)
    stale = out / io.PARTS / "stale.npz"
    stale.write_bytes(b"old")
    capsys.readouterr()
    assert main([*argv, "--out", str(out)]) == 2  # a run is never overwritten silently
    one_error_line(capsys, "already holds a run")
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    assert not stale.exists() and (out / io.RESULT).exists()
    assert "overwrite" not in json.loads((out / io.MANIFEST).read_text())["options"]
    (out / io.MANIFEST).unlink()  # parts without a manifest: refused, or cleared
    capsys.readouterr()
    assert main([*argv, "--out", str(out)]) == 2
    one_error_line(capsys, "no run manifest")
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    (out / "notes.docx").write_bytes(b"a user's file")
    capsys.readouterr()
    assert main([*argv, "--out", str(out), "--overwrite"]) == 2
    one_error_line(capsys, "notes.docx", "not cleared")
    assert (out / "notes.docx").exists() and (out / io.RESULT).exists()
    assert main([*argv, "--out", str(out), "--overwrite", "--resume"]) == 2
    one_error_line(capsys, "--overwrite and --resume exclude each other")


@pytest.mark.parametrize("argv", [
    ["demo", "--rows", "2", "--cols", "3", "--steps", "10"],
    ["glsm-creep", "--t-end", "1"],
], ids=lambda a: a[0])
def test_one_shot_commands_rerun_with_overwrite(tmp_path, capsys, argv):
    out = tmp_path / "run"
    assert main([*argv, "--out", str(out)]) == 0
    first = (out / io.RESULT).read_bytes()
    capsys.readouterr()
    assert main([*argv, "--out", str(out)]) == 2
    one_error_line(capsys, "already holds a run")
    assert (out / io.RESULT).read_bytes() == first
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    assert (out / io.RESULT).exists()


@pytest.mark.slow  # 15-20 s on 2 cores
def test_a_slow_pull_is_not_drag_dominated(tmp_path):
    """The drag warning of a fast pull (test above: V = 0.3 d/tau_bond) is absent from a
    pull 25 times slower, whose drag at the peak is a small share of the peak stress."""
    import numpy as np

    out = tmp_path / "slow"
    assert main(["stretch", *TINY, "--P", "1.0", "--seeds", "2", "--units", "intra",
                 "--speed", "2e-3", "--max-strain", "0.2", "--out", str(out)]) == 0
    r = json.loads((out / io.RESULT).read_text())
    assert r["warnings"] == {}
    s = r["per_P"]["1"]
    assert all(e is not None for e in s["fracture_strain"])
    assert np.max(s["drag_at_peak"]) < 0.25 * np.min(s["peak_stress"])


def test_constant_stress_presets_hold_the_same_time():
    """The constant-stress horizon is 100 tau under either preset, its checks at most
    2.5 tau apart and dividing it; explicit steps are kept."""
    from nanogel_jax.presets import PRESETS
    from nanogel_jax.scenes.creep import CHECK_TAU, HORIZON_TAU, Creep, creep_config

    assert creep_config("default") == Creep() == Creep(horizon=10_000, check_every=250)
    assert creep_config("fast") == Creep(horizon=5000, check_every=125)
    assert creep_config("faster") == Creep(horizon=2500, check_every=50)
    for name in PRESETS:
        c = creep_config(name)
        assert c.horizon * PRESETS[name]["dt"] == pytest.approx(HORIZON_TAU)
        assert c.check_every * PRESETS[name]["dt"] <= CHECK_TAU + 1e-12
    assert creep_config("faster", horizon=1000) == Creep(horizon=1000, check_every=50)
    assert creep_config("default", horizon=700) == Creep(horizon=700, check_every=175)
    assert creep_config("faster", horizon=97).check_every == 1  # a prime: every step
    assert creep_config("faster", 400, 200) == Creep(horizon=400, check_every=200)
    with pytest.raises(ValueError, match="horizon"):
        creep_config("fast", horizon=0)


@pytest.mark.slow
def test_weibull_fast_preset_holds_100_tau_of_euler_steps(tmp_path):
    """weibull --preset fast: Euler at dt = 0.02 under load for the default 100 tau
    (5000 steps, checks every 125), the preparation at the default dt; the manifest holds
    the steps, so the run resumes; result.json names the preset."""
    out = tmp_path / "fast"
    argv = ["weibull", *TINY, "--P", "1.0", "--stress", "0.004", "--seeds", "2",
            "--preset", "fast", "--out", str(out)]
    assert main(argv) == 0
    r = json.loads((out / io.RESULT).read_text())
    assert (r["horizon_steps"], r["check_every_steps"]) == (5000, 125)
    assert r["params"]["dt"] == 0.02 and r["preset"]["name"] == "fast"
    assert r["preparation"]["dt"] == 0.01
    options = json.loads((out / io.MANIFEST).read_text())["options"]
    assert (options["horizon"], options["check_every"]) == (5000, 125)
    assert options["draw_substeps"] == 2  # the default's two steps' draws
    assert main([*argv, "--resume"]) == 0
    assert json.loads((out / io.RESULT).read_text())["per_P"] == r["per_P"]


@pytest.mark.slow
def test_a_fast_run_that_drew_its_own_numbers_resumes_only_so(tmp_path, capsys):
    """A run folder of the fast preset without draw_substeps in its manifest drew its
    own numbers (``--draw-substeps 1``): resuming it under the preset's shared draws is
    refused, naming the option; with ``--draw-substeps 1`` it resumes."""
    out = tmp_path / "own"
    argv = ["weibull", *TINY, "--P", "1.0", "--stress", "0.004", "--seeds", "1",
            "--horizon", "100", "--preset", "fast", "--out", str(out)]
    assert main([*argv, "--draw-substeps", "1"]) == 0
    options = json.loads((out / io.MANIFEST).read_text())["options"]
    assert "draw_substeps" not in options  # at its implicit value
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 2
    one_error_line(capsys, "draw_substeps")
    assert main([*argv, "--draw-substeps", "1", "--resume"]) == 0
    preset = json.loads((out / io.RESULT).read_text())["preset"]
    assert preset["name"] == "fast" and preset["draw_substeps"] == 1  # not the validated


def _realisation_bytes():
    """What a compiled run of one realisation of the TINY sample counts (scenes/cli)."""
    import nanogel_jax as ng
    from nanogel_jax import memory

    return memory.run_bytes(ng.make_model(2, 3).state_bytes())


def test_a_sweep_larger_than_the_memory_budget_runs_in_smaller_batches(tmp_path, capsys):
    """--memory-budget that holds two of the sweep's four realisations: the constant-stress
    batch is cut to two rows, and every number is the one of the batch of four."""
    per = _realisation_bytes()
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*WEIBULL, "--out", str(whole)]) == 0
    capsys.readouterr()
    assert main([*WEIBULL, "--out", str(cut), "--memory-budget", str(int(2.5 * per))]) == 0
    out = capsys.readouterr().out
    assert "4 realisations together would need" in out and "batches of 2" in out
    assert _numbers(cut) == _numbers(whole)
    assert json.loads((cut / io.MANIFEST).read_text())["options"]["memory_budget"] == int(2.5 * per)
    assert "memory_budget" not in json.loads((whole / io.MANIFEST).read_text())["options"]


@pytest.mark.parametrize("argv, budget, words", [
    (STRETCH, 1.5, ["2 realisations of one P (--seeds)", "only 1 fit", "--memory-budget"]),
    (["rate-sweep", *TINY, "--P", "0.8", "--P", "1.0", "--seeds", "1", "--speed", "0.2"], 1.5,
     ["2 realisations of a speed (--P x --seeds)", "only 1 fit", "--memory-budget"]),
    (WEIBULL, 0.5, ["--memory-budget", "one realisation needs about"]),
])
def test_a_memory_budget_too_small_is_refused_before_anything_runs(tmp_path, capsys, argv,
                                                                   budget, words):
    out = tmp_path / "run"
    size = str(int(budget * _realisation_bytes()))
    assert main([*argv, "--memory-budget", size, "--out", str(out)]) == 2
    one_error_line(capsys, *words)
    assert not out.exists()


def test_a_memory_budget_that_is_not_a_size_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main([*WEIBULL, "--memory-budget", "8XB"])
    assert exc.value.code == 2
    assert "memory size" in capsys.readouterr().err


def test_each_P_reads_its_records_from_the_part_that_pulled_it(tmp_path):
    """P values pulled together share one part (``P0.8_1``), P pulled alone have their
    own (``P0.6``): ``records_by_P`` gives each P its own members, in seed order, and
    None for a P whose part is not written."""
    import numpy as np

    from nanogel_jax.scenes.stretch_cli import part_name, records_by_P

    n = 3
    both = {"fracture_strain": np.arange(2 * n, dtype=float),
            "strain": np.arange(2 * n * 4, dtype=float).reshape(2 * n, 4)}
    alone = {"fracture_strain": 10 + np.arange(n, dtype=float),
             "strain": np.zeros((n, 4))}
    io.save_part(tmp_path, part_name([0.8, 1.0]), both)
    io.save_part(tmp_path, part_name([0.6]), alone)
    got = records_by_P(tmp_path, [0.6, 0.8, 1.0, 0.9], n)
    np.testing.assert_array_equal(got["0.8"]["fracture_strain"], [0, 1, 2])
    np.testing.assert_array_equal(got["1"]["fracture_strain"], [3, 4, 5])
    np.testing.assert_array_equal(got["1"]["strain"], both["strain"][n:])
    np.testing.assert_array_equal(got["0.6"]["fracture_strain"], [10, 11, 12])
    assert got["0.9"] is None
