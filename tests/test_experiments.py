"""Experiments as data: a paired pull is validated, converts its units, resumes from its
checkpoint with the numbers of an uninterrupted run, and its claims read its records."""

import json
from pathlib import Path

import numpy as np
import pytest

from nanogel_jax import io
from nanogel_jax.experiments import pull
from nanogel_jax.experiments.pull import PairedPull, run_pull
from nanogel_jax.experiments.readings import plans, stretch_claims
from nanogel_jax.experiments.validation import (
    _relative_difference,
    fracture_verdict,
    stress_verdict,
)
from nanogel_jax.model import make_model

TINY = PairedPull(3, 4, 5e-3, seeds=(0, 1), max_strain=0.1, integrator="euler", dt=0.04)


@pytest.mark.parametrize("change, word", [
    ({"units": "kappa"}, "units"), ({"speed": 0.0}, "speed"), ({"P": (0.8, 0.8)}, "P"),
    ({"dt": -1.0}, "dt"),
])
def test_a_pull_is_refused_before_it_runs(change, word):
    with pytest.raises(ValueError, match=word):
        PairedPull(**{**TINY.to_dict(), **change, "seeds": (0,), "P": change.get("P", (0.8, 1.0)),
                      "params": ()})


def test_bond_units_convert_the_stated_speed():
    bond = PairedPull(12, 15, 1e-3, units="bond")
    assert bond.model_speed == pytest.approx(1e-3 / 6)
    assert PairedPull(12, 15, 1e-3).model_speed == 1e-3
    # every plan's pulls are valid configurations with distinct folders
    names = [n for plan in plans().values() for n in plan]
    assert len(names) == len(set(names))


@pytest.mark.slow  # 25-30 s on 2 cores
def test_interrupted_pull_resumes_bit_identical(tmp_path, monkeypatch):
    whole = run_pull(TINY, tmp_path / "whole")
    stretch = pull.run_stretch

    class Interrupt(Exception):
        pass

    calls = []

    def interrupted(*args, on_chunk=None, **kwargs):
        def stop_after_two(*chunk):
            on_chunk(*chunk)
            calls.append(chunk[2])
            if len(calls) == 2:
                raise Interrupt

        return stretch(*args, on_chunk=stop_after_two, **kwargs)

    monkeypatch.setattr(pull, "run_stretch", interrupted)
    with pytest.raises(Interrupt):
        run_pull(TINY, tmp_path / "resumed")
    assert (tmp_path / "resumed" / pull.CHECKPOINT).exists()
    assert not (tmp_path / "resumed" / io.RESULT).exists()
    st = pull.pull_status(TINY, tmp_path / "resumed")  # where the interrupted pull stands
    assert st["state"] == "partial" and st["done"] == calls[-1] < st["steps"]
    assert 0 < st["strain"] < TINY.max_strain and st["wall_s"] > 0 and st["left_s"] > 0
    monkeypatch.setattr(pull, "run_stretch", stretch)
    resumed = run_pull(TINY, tmp_path / "resumed")
    assert pull.pull_status(TINY, tmp_path / "resumed")["state"] == "finished"
    assert not (tmp_path / "resumed" / pull.CHECKPOINT).exists()  # finished: records only
    with np.load(tmp_path / "whole" / "records.npz") as a, \
            np.load(tmp_path / "resumed" / "records.npz") as b:
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert json.dumps(resumed["per_P"]) == json.dumps(whole["per_P"])  # NaN-safe
    with pytest.raises(io.RunFolderError):  # a folder holds one experiment
        run_pull(PairedPull(3, 4, 4e-3, seeds=(0, 1), max_strain=0.1),
                 _unfinished_copy(tmp_path))
    with np.load(tmp_path / "whole" / "records.npz") as data:
        claims = stretch_claims(whole, {k: data[k] for k in data.files})
    assert claims["stable_only_loses"] == {"max_gain": 0, "max_labile": 0}
    assert np.isfinite(claims["later"]["mean"])


def test_status_reads_each_pull_from_its_folder(tmp_path):
    """Finished, not started and another experiment's folder, from their files alone;
    the table has a line per pull and counts the states."""
    from nanogel_jax.experiments.readings import status_table

    src = Path(__file__).parent.parent / "docs" / "results" / "readings"
    name = "8x10_V0.0003_rk40.01"
    exp = plans()["validation"][name]
    done = pull.pull_status(exp, src / name)
    res = json.loads((src / name / io.RESULT).read_text())
    assert done["state"] == "finished" and done["wall_s"] == res["wall_s"]
    assert done["strain"] >= exp.max_strain - exp.record_strain
    # the pull's steps: max_strain over V dt, in whole records
    per_strain = exp.stretch().steps_per_strain(make_model(8, 10), exp.pull_params(0.8))
    assert done["steps"] >= exp.max_strain * per_strain
    assert done["steps"] < (exp.max_strain + exp.record_strain) * per_strain
    assert pull.pull_status(exp, tmp_path / name)["state"] == "not started"
    _unfinished_copy(tmp_path)  # a folder holding TINY's configuration
    assert pull.pull_status(exp, tmp_path / "other")["state"] == "another experiment"
    table = status_table({name: exp, "other": exp}, src).splitlines()
    assert len(table) == 3 and table[0].startswith(name) and "finished" in table[0]
    assert table[-1] == "1 finished, 1 not started"


def _unfinished_copy(tmp_path):
    """A folder holding another experiment's configuration and no result."""
    folder = tmp_path / "other"
    folder.mkdir()
    io.write_json(folder / pull.CONFIG, TINY.to_dict())
    return folder


def test_fracture_verdict_has_three_values():
    """Inside +-5%: passes; wholly outside: fails; straddling a bound: unresolved."""
    assert fracture_verdict((-0.03, 0.04)) == "passes"
    assert fracture_verdict((0.06, 0.2)) == "fails"
    assert fracture_verdict((-0.3, -0.051)) == "fails"
    assert fracture_verdict((-0.2, 0.3)) == "unresolved"
    assert fracture_verdict((0.01, 0.08)) == "unresolved"
    assert fracture_verdict((float("nan"), 0.0)) == "unresolved"


def test_relative_difference_interval_is_the_paired_t_interval():
    """fast = ref * (1 + d) with d of known mean and spread: the interval is
    mean(d') +- t_{0.975, n-1} sd(d') / sqrt(n), d' = (fast - ref) / mean(ref)."""
    from scipy import stats

    ref = np.array([0.16, 0.17, 0.15, 0.16, 0.165, 0.155])
    fast = ref + np.array([0.002, -0.001, 0.003, 0.0, 0.001, -0.002])
    rel, (lo, hi), n = _relative_difference(fast, ref)
    d = (fast - ref) / ref.mean()
    half = stats.t.ppf(0.975, 5) * d.std(ddof=1) / np.sqrt(6)
    assert n == 6 and rel == pytest.approx(fast.mean() / ref.mean() - 1)
    assert (lo, hi) == pytest.approx((rel - half, rel + half))
    # a non-finite member drops out of both arms
    rel2, _, n2 = _relative_difference(np.append(fast, np.nan), np.append(ref, 0.2))
    assert n2 == 6 and rel2 == pytest.approx(rel)


def test_stress_verdict_separates_integration_error_from_sampling_noise():
    """Within 2% of the peak: passes; a difference beyond 2% by more than 3 standard
    errors at some record: fails; beyond 2% but within the noise: unresolved."""
    rng = np.random.default_rng(0)
    curve = np.linspace(0.0, 1.0, 20)  # peak 1
    ref = np.tile(curve, (8, 1)) + rng.normal(0, 0.001, (8, 20))
    below = curve < 0.9
    assert stress_verdict(ref + 0.01, ref, below)[0] == "passes"
    verdict, err, z = stress_verdict(ref + 0.05, ref, below)
    assert verdict == "fails" and err == pytest.approx(0.05, rel=2e-3) and z > 10
    noisy = ref + 0.03 + rng.normal(0, 0.1, (8, 20))  # 3% off, but 0.035 standard error
    assert stress_verdict(noisy, ref, below)[0] == "unresolved"
    assert stress_verdict(ref, ref, np.zeros(20, bool))[0] == "unresolved"  # no record


def test_stress_bias_is_the_paired_mean_of_the_per_seed_offsets_below_yield():
    """A constant offset is found exactly with no spread; noisy offsets give the mean of
    the per-seed means over the records below yield and its paired standard error; the
    records at and past yield do not count."""
    from nanogel_jax.experiments.validation import stress_bias

    rng = np.random.default_rng(1)
    curve = np.linspace(0.0, 2.0, 20)  # peak 2
    ref = np.tile(curve, (8, 1)) + rng.normal(0, 0.001, (8, 20))
    peak = ref.mean(axis=0).max()
    below = curve < 1.5
    mean, sem = stress_bias(ref + 0.01, ref, below)
    assert mean == pytest.approx(0.01 / peak, rel=1e-9) and sem == pytest.approx(0, abs=1e-12)
    noise = rng.normal(0.002, 0.05, (8, 20))
    fast = ref + noise
    fast[:, ~below] += 1.0  # past yield: ignored
    per_seed = noise[:, below].mean(axis=1) / peak
    mean, sem = stress_bias(fast, ref, below)
    assert mean == pytest.approx(per_seed.mean(), rel=1e-9)
    assert sem == pytest.approx(per_seed.std(ddof=1) / np.sqrt(8), rel=1e-9)
    assert np.isnan(stress_bias(ref, ref, np.zeros(20, bool))[0])  # no record below yield


def test_the_validation_pools_the_seed_blocks_finished_under_both_settings(tmp_path):
    """A second block of seeds (here the committed 8x10 pulls at 3e-4 d/tau copied as
    the block of seeds 8-15) joins the comparison once both settings have finished it:
    16 pairs, the same means, the paired interval of the 16; a block finished under one
    setting only is left out."""
    import shutil

    from nanogel_jax.experiments.validation import DEFAULT, FASTER, _tag, validation_table

    src = Path(__file__).parent.parent / "docs" / "results" / "readings"
    names = [f"8x10_V0.0003_{_tag(s)}" for s in (FASTER, DEFAULT)]
    for name in names:
        shutil.copytree(src / name, tmp_path / name)
    one = [r for r in validation_table(tmp_path) if r["draws"] == "shared"]
    shutil.copytree(src / names[0], tmp_path / f"{names[0]}_seeds8-15")
    assert [r["n_paired"] for r in validation_table(tmp_path)] == [r["n_paired"] for r in one]
    shutil.copytree(src / names[1], tmp_path / f"{names[1]}_seeds8-15")
    two = validation_table(tmp_path)
    assert [r["n_paired"] for r in one] == [8, 8] and [r["n_paired"] for r in two] == [16, 16]
    for a, b in zip(one, two, strict=True):
        assert b["relative_difference"] == pytest.approx(a["relative_difference"])
        assert b["eps_b_fast"] == pytest.approx(a["eps_b_fast"])
    fast, ref = ([x for x in json.loads((tmp_path / n / io.RESULT).read_text())["per_P"]
                  ["0.8"]["fracture_strain"]] for n in names)
    end = two[0]["compared_to_strain"]  # finite: some RK4 members outlast the pull
    fast, ref = (np.minimum(np.array([np.inf if x is None else x for x in v] * 2), end)
                 for v in (fast, ref))
    assert tuple(two[0]["ci95"]) == pytest.approx(_relative_difference(fast, ref)[1])
    assert two[0]["wall_s"] == pytest.approx([2 * w for w in one[0]["wall_s"]])


def test_a_block_whose_members_all_fractured_censors_nothing(tmp_path):
    """The committed 3e-4 d/tau blocks: in the second (seeds 8-15) every P = 0.8 member
    of both settings fractured, so its pulls stopped at their last fracture (about 0.29
    and 0.36) and censor nothing; the pooled comparison keeps the first block's end
    (0.46, where RK4 members still held), and every P = 1 member fractured in both."""
    import shutil

    from nanogel_jax.experiments.validation import DEFAULT, FASTER, _tag, validation_table

    src = Path(__file__).parent.parent / "docs" / "results" / "readings"
    for s in (FASTER, DEFAULT):
        shutil.copytree(src / f"8x10_V0.0003_{_tag(s)}", tmp_path / f"8x10_V0.0003_{_tag(s)}")
    first = [r for r in validation_table(tmp_path) if r["draws"] == "shared"]
    for s in (FASTER, DEFAULT):
        name = f"8x10_V0.0003_{_tag(s)}_seeds8-15"
        shutil.copytree(src / name, tmp_path / name)
        eps = json.loads((src / name / io.RESULT).read_text())["per_P"]["0.8"]["fracture_strain"]
        assert None not in eps and max(eps) < 0.4
    pooled = [r for r in validation_table(tmp_path) if r["draws"] == "shared"]
    assert [r["n_paired"] for r in pooled] == [16, 16]
    assert pooled[0]["compared_to_strain"] == first[0]["compared_to_strain"] > 0.45
    assert [r["compared_to_strain"] for r in (first[1], pooled[1])] == [None, None]
    assert pooled[0]["claim_3_to_strain"] == first[0]["claim_3_to_strain"]


def test_the_validation_markdown_has_a_cell_per_column_and_the_seed_count(tmp_path):
    import shutil

    from nanogel_jax.experiments.validation import (
        DEFAULT,
        FASTER,
        _tag,
        validation_markdown,
        validation_table,
    )

    src = Path(__file__).parent.parent / "docs" / "results" / "readings"
    for s in (FASTER, DEFAULT):
        for suffix in ("", "_seeds8-15"):
            name = f"8x10_V0.0003_{_tag(s)}{suffix}"
            shutil.copytree(src / name, tmp_path / name)
    lines = validation_markdown(tmp_path).splitlines()
    rows = validation_table(tmp_path)
    assert len(lines) == 2 + len(rows)
    cells = [line.count("|") for line in lines]
    assert len(set(cells)) == 1, cells
    header = [c.strip() for c in lines[0].split("|")]
    for line, row in zip(lines[2:], rows, strict=True):
        values = dict(zip(header, (c.strip() for c in line.split("|")), strict=True))
        assert values["paired seeds"] == str(row["n_paired"])
        assert values["fracture strain"] == row["fracture_strain"]
        mean, sem = row["stress_bias_below_yield"]
        assert (values["mean difference below yield / peak, paired"]
                == f"{100 * mean:+.2f}% +- {100 * sem:.2f}%")
        assert (values["seeds at the default's record / within 0.025"]
                == f"{row['same_record']} / {row['near']}")
        assert 0 <= row["same_record"] <= row["near"] <= row["n_paired"]
    # the committed all-stable pulls of these blocks fracture at the default's record at
    # every seed (docs/reproduction.md), the healing ones part at some
    assert [(r["same_record"], r["near"]) for r in rows if r["P"] == 1] == [(16, 16)]
    assert [r["same_record"] < r["n_paired"] for r in rows if r["P"] == 0.8] == [True]


def test_the_validation_figure_draws_every_paired_seed_at_its_strains():
    """One panel per sample and speed of the setting, every seed of both P at (default, fast), and
    the rows' pairs are the strains the relative difference is computed from."""

    from nanogel_jax.experiments.validation import _relative_difference, validation_table
    from nanogel_jax.plotting import validation_figure

    rows = validation_table(Path(__file__).parent.parent / "docs" / "results" / "readings")
    setting = rows[0]["setting"]
    mine = [r for r in rows if r["setting"] == setting]
    for r in mine:
        fast, ref = r["eps_b_pairs"]
        assert len(fast) == len(ref) == r["n_paired"]
        assert _relative_difference(fast, ref)[0] == pytest.approx(r["relative_difference"])
    fig = validation_figure(rows, setting)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert sorted(ax.get_title().splitlines()[0] for ax in panels) == sorted(
        f"{r['sample']}, V = {r['V']:g} d/tau" for r in mine if r["P"] == 1)
    for ax in panels:
        sample, _, _, V, _ = ax.get_title().split()[:5]
        sample, V = sample.rstrip(","), float(V)
        assert ax.get_title().count(" seeds: ") == 2  # both P, with their verdicts
        points = {tuple(p) for line in ax.lines if line.get_linestyle() == "None"
                  for p in line.get_xydata()}
        pairs = {(b, a) for r in mine if (r["sample"], r["V"]) == (sample, V)
                 for a, b in zip(*r["eps_b_pairs"], strict=True)}
        assert points == pairs
    with pytest.raises(ValueError, match="setting"):
        validation_figure(rows, "no such setting")
