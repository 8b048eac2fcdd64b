"""Prepared samples: ``nanogel prepare --out`` and the scenes' ``--from`` give the numbers
of a scene that prepares its own realisations; files that do not fit are refused before
anything runs; identically prepared realisations are found and reported."""

import json

import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import checkpoint, io
from nanogel_jax.cli import main
from nanogel_jax.scenes.samples import identical_groups, independence_note

SAMPLE = ["--rows", "2", "--cols", "3", "--n-equilibrate", "50"]
PULL = ["--max-strain", "0.06", "--speed", "1e-2", "--no-progress"]


def _result(folder):
    return json.loads((folder / io.RESULT).read_text())


@pytest.mark.slow  # 20-25 s on 2 cores
def test_a_stretch_from_a_prepared_file_repeats_the_stretch_that_prepares(tmp_path, capsys):
    state_file = tmp_path / "prepared.npz"
    assert main(["prepare", *SAMPLE, "--P", "0.8", "--seeds", "2", "--out",
                 str(state_file)]) == 0
    assert f"wrote {state_file}" in capsys.readouterr().out
    header = checkpoint.read_header(state_file)
    assert header["batch"] == [2]
    assert header["prepared"]["seeds"] == [0, 1]
    assert header["prepared"]["options"]["P"] == 0.8

    assert main(["stretch", *SAMPLE, *PULL, "--P", "0.8", "--seeds", "2",
                 "--out", str(tmp_path / "own")]) == 0
    # --from takes the file's realisations, whatever --seeds says
    assert main(["stretch", *SAMPLE, *PULL, "--P", "0.8", "--seeds", "5", "--from",
                 str(state_file), "--out", str(tmp_path / "from")]) == 0
    own, started = _result(tmp_path / "own"), _result(tmp_path / "from")
    assert started["seeds"] == own["seeds"] == {"0.8": [0, 1]}
    assert started["per_P"] == own["per_P"]
    # the preparation stated in steps and in tau (50 steps x dt 0.01; 6 units: no notch)
    assert own["preparation"] == {"n_equilibrate_steps": 50, "dt": 0.01, "integrator": "rk4",
                                  "duration_tau": 0.5, "notch": False}
    assert started["preparation"] == {**own["preparation"], "from_file": str(state_file)}
    assert "preparation: 50 rk4 steps x dt 0.01 = 0.5 tau" in capsys.readouterr().out
    manifest = io.read_manifest(tmp_path / "from")
    assert manifest["options"]["from_file"] == str(state_file)
    assert manifest["options"]["seeds"] == 2


@pytest.mark.parametrize("argv, words", [
    (["--P", "1.0"], ["prepared at P = 0.8", "--P must be that one value"]),
    (["--P", "0.8", "--P", "1.0"], ["--P must be that one value"]),
    (["--P", "0.8", "--kT", "0.01"], ["prepared with --kT", "this command has 0.01"]),
    (["--P", "0.8", "--chemistry", "any"], ["prepared with --chemistry pair"]),
    (["--P", "0.8", "--cols", "4"], ["prepared with --cols 3", "has 4"]),
    (["--P", "0.8", "--no-reform"], ["prepared without --no-reform", "command gives it"]),
])
def test_a_file_of_other_options_is_refused_before_anything_runs(tmp_path, capsys, argv,
                                                                   words):
    state_file = tmp_path / "prepared.npz"
    assert main(["prepare", *SAMPLE, "--P", "0.8", "--seeds", "2", "--out",
                 str(state_file)]) == 0
    capsys.readouterr()
    out = tmp_path / "run"
    assert main(["stretch", *SAMPLE, *PULL, *argv, "--from", str(state_file),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert not out.exists()


def test_files_without_a_preparation_record_or_missing_are_refused(tmp_path, capsys):
    model = ng.make_model(2, 3)
    bare = checkpoint.save_state(tmp_path / "bare.npz", model, ng.stack_states(
        [ng.init_state(model, 0)]))
    for path, words in ((bare, "records no preparation"), (tmp_path / "nowhere.npz",
                                                           "no such file")):
        assert main(["weibull", *SAMPLE, "--P", "0.8", "--stress", "0.1", "--from",
                     str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert words in err, err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow  # 25-50 s on 2 cores
def test_the_preparation_is_stated_at_the_dt_it_ran_with(tmp_path):
    """A smaller --dt shortens the preparation in tau (the fast preset prepares at the
    default dt, or with its own over the same 0.5 tau under --prepare-with preset);
    result.json says so."""
    for extra, steps, dt, integrator in (
            (["--dt", "0.005"], 50, 0.005, "rk4"), (["--preset", "fast"], 50, 0.01, "rk4"),
            (["--preset", "fast", "--prepare-with", "preset"], 25, 0.02, "euler")):
        out = tmp_path / "-".join(extra)
        assert main(["stretch", *SAMPLE, *PULL, "--seeds", "1", *extra, "--out",
                     str(out)]) == 0
        prep = _result(out)["preparation"]
        assert (prep["n_equilibrate_steps"], prep["dt"], prep["integrator"]) == (
            steps, dt, integrator)
        assert prep["duration_tau"] == pytest.approx(steps * dt)


@pytest.mark.parametrize("argv, words", [
    (["--preset", "fast", "--prepare-with", "preset", "--n-equilibrate", "51"],
     ["--n-equilibrate", "must be a multiple of 2", "dt = 0.02", "got 51"]),
    (["--preset", "faster", "--prepare-with", "preset", "--n-equilibrate", "50"],
     ["must be a multiple of 4", "got 50"]),
    (["--preset", "fast", "--prepare-with", "preset", "--from", "prepared.npz"],
     ["--prepare-with preset and --from", "the file's"]),
])
def test_a_preparation_with_the_preset_that_cannot_run_is_refused(tmp_path, capsys,
                                                                    monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(["weibull", "--rows", "2", "--cols", "3", "--P", "0.8", "--stress", "0.1",
                 "--no-progress", *argv, "--out", "run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(w in err[0] for w in words), err
    assert not (tmp_path / "run").exists()


def test_prepare_refuses_to_replace_a_file_unless_told(tmp_path, capsys):
    state_file = tmp_path / "prepared.npz"
    state_file.write_bytes(b"keep me")
    assert main(["prepare", *SAMPLE, "--seeds", "1", "--out", str(state_file)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert state_file.read_bytes() == b"keep me"


@pytest.mark.slow
def test_identically_prepared_realisations_are_found_and_reported(tmp_path, capsys):
    """Without a notch, P = 1 draws nothing in the preparation: every seed prepares the
    same network. At P = 0.8 the types differ."""
    model = ng.make_model(5, 10)
    batch = ng.stack_states([ng.init_state(model, s) for s in range(3)])
    same = ng.prepare(model, batch, ng.Params(P=1.0), notch=False)
    differ = ng.prepare(model, batch, ng.Params(P=0.8), notch=False)
    np.testing.assert_array_equal(identical_groups(same), [0, 0, 0])
    np.testing.assert_array_equal(identical_groups(differ), [0, 1, 2])
    assert independence_note([0, 1, 2], [4, 5, 6]) is None
    assert "seeds 4, 5, 6 start from identical" in independence_note([0, 0, 0], [4, 5, 6])

    out = tmp_path / "run"
    assert main(["stretch", *SAMPLE, *PULL, "--P", "1.0", "--seeds", "2", "--notch", "off",
                 "--out", str(out)]) == 0
    assert "note (P = 1): seeds 0, 1 start from identical" in capsys.readouterr().out
    assert "seeds 0, 1" in _result(out)["not_independent"]["P = 1"]
    assert main(["stretch", *SAMPLE, *PULL, "--P", "0.8", "--seeds", "2",
                 "--out", str(tmp_path / "other")]) == 0
    assert "not_independent" not in _result(tmp_path / "other")


def test_a_preparation_with_the_fast_preset_breaks_the_bonds_the_default_breaks():
    """``--prepare-with preset`` under ``--preset fast`` equilibrates with Euler at dt =
    0.02 for half the steps (the same tau), its kinetics firing with the draws of the
    default's two steps it spans: on a sample where the equilibration breaks bonds, every
    seed keeps the same bonds as the default's RK4 preparation, at positions that differ
    by Euler's error (nonzero, small against the bond length Delta = 1)."""
    import types

    from nanogel_jax.presets import with_preset
    from nanogel_jax.scenes.samples import prepared_batch
    from nanogel_jax.state import bond_counts

    model, params = with_preset("fast", ng.make_model(5, 10, loading="stress"),
                                ng.Params(P=0.8, stress=0.0))
    seeds = list(range(8))
    initial = ng.stack_states([ng.init_state(model, s) for s in seeds])
    prepared = {}
    for prepare_with in ("default", "preset"):
        args = types.SimpleNamespace(preset="fast", prepare_with=prepare_with,
                                     n_equilibrate=200, notch="auto")
        prepared[prepare_with] = prepared_batch(model, params, seeds, args)
    rk4, euler = prepared["default"], prepared["preset"]
    broke = (np.asarray(bond_counts(initial.bonds)["total"])
             - np.asarray(bond_counts(rk4.bonds)["total"]))
    assert np.all(broke > 0), broke  # the equilibration broke bonds in every seed
    for name in ("i", "j", "occupied", "labile", "weight"):
        np.testing.assert_array_equal(getattr(euler.bonds, name), getattr(rk4.bonds, name))
    dx = np.abs(np.asarray(euler.positions) - np.asarray(rk4.positions)).max()
    assert 0 < dx < 1e-2, dx
