"""`nanogel reproduce`: the experiment list, resumption, the report and its claims.

The quick reproduction itself (8x10, several minutes) is the slow test at the end: it
checks the claims docs/model.md s.4 makes that the quick design can check.
"""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nanogel_jax import cli, io
from nanogel_jax.analysis import claims
from nanogel_jax.experiments import publication, report


@pytest.mark.parametrize("quick", [False, True])
def test_every_experiment_is_a_valid_command(quick):
    parser = cli.build_parser()
    for exp in publication.experiments(quick):
        args = parser.parse_args([*exp.argv, "--out", "unused"])
        assert callable(args.func), exp.name


def test_unknown_experiment_is_named(tmp_path):
    with pytest.raises(ValueError, match="--only: unknown experiment 'strech'"):
        publication.run_all(tmp_path, quick=True, only=["strech"])


def _stretch_result(eps_08, eps_1, stress_08, stress_1, sd=0.001):
    n = len(eps_08)
    strain = np.linspace(0.0, 0.2, len(stress_08))

    def entry(eps, stress):
        return {"fracture_strain": list(eps), "peak_stress": [max(stress)] * n,
                "drag_at_peak": [0.0] * n, "strain": strain.tolist(),
                "stress_mean": list(stress), "stress_std": [sd] * len(stress),
                "P_of_strain": np.linspace(0.8, 0.7, len(stress)).tolist(),
                "P_of_strain_std": [0.01] * len(stress)}

    return {"paired": True, "speed": 2e-3, "stress_normalisation": "test",
            "per_P": {"0.8": entry(eps_08, stress_08), "1": entry(eps_1, stress_1)}}


def test_paired_difference_and_claims_from_known_numbers():
    rise = np.concatenate([np.linspace(0, 0.01, 20), np.linspace(0.01, 0.0, 10)])
    # the last P = 0.8 member did not fracture by the end of the pull (strain 0.2): it
    # counts at 0.2, a lower bound; a pair whose P = 1 member did not fracture is left out
    st = _stretch_result([0.12, 0.13, 0.125, math.nan, 0.15], [0.10, 0.11, 0.104, 0.09,
                                                              math.nan], rise, rise + 0.0001)
    d = claims.paired_difference(st)
    diffs = np.array([0.02, 0.02, 0.021, 0.2 - 0.09])
    assert d["n_pairs"] == 4 and d["n_censored_a"] == 1 and d["n_left_out"] == 1
    assert d["mean"] == pytest.approx(diffs.mean())
    assert d["sem"] == pytest.approx(diffs.std(ddof=1) / math.sqrt(4))
    # a P = 1 member that never fractured leaves the claim undecided, however large z
    unbounded = _stretch_result([0.12, 0.13, 0.125, 0.15], [0.10, 0.11, 0.104, math.nan],
                                rise, rise + 0.0001)
    assert not claims.claims({"stretch": unbounded})[0]["holds"]
    st = _stretch_result([0.12, 0.13, 0.125, 0.122], [0.10, 0.11, 0.104, 0.09], rise,
                         rise + 0.0001)
    strain = np.tile(np.linspace(0.0, 0.2, 30), (4, 1))
    falling = np.tile(np.linspace(0.8, 0.7, 30), (4, 1)) + np.arange(4)[:, None] * 0.01
    members = {"strain": strain, "stable_fraction": falling,
               "fracture_strain": np.array([0.1, 0.12, 0.14, np.nan])}
    found = claims.claims({"stretch": st, "stretch_members": {"0.8": members}})
    assert [c["holds"] for c in found] == [True, True, True], found
    # the same curves shifted apart by 10 sem below yield no longer coincide; a flat
    # P(eps) does not fall
    flat = dict(members, stable_fraction=np.full((4, 30), 0.8))
    far = claims.claims({"stretch": _stretch_result([0.1] * 4, [0.1] * 4, rise,
                                                    rise + 0.005),
                         "stretch_members": {"0.8": flat}})
    assert [c["holds"] for c in far] == [False, False, False]


def test_rate_maximum_needs_an_interior_peak_and_a_fractured_slowest_speed():
    def sweep(rates, eps, end=0.3):
        return {"rate": rates, "end_strain": end, "per_P": {"0.8": {"fracture_strain": eps}}}

    fast = sweep([1e-2, 1e-3], [[0.05, 0.052, 0.051], [0.20, 0.21, 0.19]])
    peak = sweep([1e-4], [[0.10, 0.11, 0.12]])

    def claim(*sweeps):
        found = claims.claims(dict(zip(claims.RATE_SWEEPS, sweeps, strict=True)))
        assert len(found) == 1, found
        return found[0]

    assert claim(fast, peak)["holds"] is True
    rising = sweep([1e-4], [[0.25, 0.26, 0.27]])  # largest at the slowest speed
    assert claim(fast, rising)["holds"] is False
    # an unfractured realisation counts at the end strain (0.3): the slowest speed is
    # then only a lower bound, and the claim is undecided
    censored = sweep([1e-4], [[0.10, 0.11, math.nan]])
    c = claim(fast, censored)
    assert c["holds"] is None and "1 not fractured" in c["measured"], c


def test_rerun_skips_finished_experiments_and_the_report_is_written(tmp_path, monkeypatch,
                                                                    capsys):
    tiny = [publication.Experiment("preparation", "tiny", "preparation", {
        "rows": 3, "cols": 4, "seeds": 2, "P": (0.5, 1.0), "n_equilibrate": 20})]
    monkeypatch.setattr(publication, "experiments", lambda quick=False: tiny)
    summary = publication.run_all(tmp_path, quick=True, progress=False)
    first = io.read_json(tmp_path / "preparation" / io.RESULT)
    assert summary["experiments"]["preparation"]["finished"]
    prep = summary["tables"]["preparation"]
    assert set(prep) == {"0.5", "1"}
    # P = 1 makes every surviving bond stable; P = 0.5 about half
    assert prep["1"]["stable_fraction"][0] == pytest.approx(1.0)
    assert 0.0 < prep["0.5"]["stable_fraction"][0] < 1.0
    assert 0.0 < prep["1"]["surviving_fraction"][0] <= 1.0
    markdown = (tmp_path / report.REPORT).read_text()
    assert markdown.startswith("# Reproduction report")
    # the report names the code each result came from (this checkout's commit)
    commit = io.source_commit()
    assert summary["experiments"]["preparation"]["source_commit"] == commit
    assert report._short_commit(commit) in markdown
    publication.run_all(tmp_path, quick=True, progress=False)
    assert "preparation: done" in capsys.readouterr().out
    assert io.read_json(tmp_path / "preparation" / io.RESULT) == first


def _reproduce_quick(out, *only):
    """`nanogel reproduce --quick` in a fresh process with two host devices, as the
    committed quick report was run (twice as fast as one device on two cores)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    argv = [sys.executable, "-m", "nanogel_jax", "reproduce", "--quick", "--out", str(out),
            "--no-progress", *(x for name in only for x in ("--only", name))]
    done = subprocess.run(argv, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """`nanogel reproduce --quick` once for the slow tests below (8x10); with
    ``NANOGEL_QUICK_RUN=<folder>`` the tests read that finished quick run of the same
    source instead (its results record the commit) and rerun only its preparation."""
    given = os.environ.get("NANOGEL_QUICK_RUN")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("reproduce_quick")
    _reproduce_quick(out)
    return out


def _claim(out, start):
    found = [c for c in claims.claims(report.load_results(out))
             if c["claim"].startswith(start)]
    assert len(found) == 1, found
    return found[0]


@pytest.mark.slow
def test_quick_reproduction_finishes_and_regenerates_the_same_numbers(quick_run, tmp_path):
    summary = io.read_json(quick_run / report.SUMMARY)
    assert all(e["finished"] for e in summary["experiments"].values())
    _reproduce_quick(tmp_path, "preparation")
    assert io.read_json(tmp_path / "preparation" / io.RESULT)["versions"]["devices"] == 2
    assert (io.read_json(tmp_path / "preparation" / io.RESULT)["per_P"]
            == io.read_json(quick_run / "preparation" / io.RESULT)["per_P"])


@pytest.mark.slow
def test_quick_curves_coincide_below_yield(quick_run):
    c = _claim(quick_run, "below yield")
    assert c["holds"], (c["claim"], c["measured"])


@pytest.mark.slow
def test_quick_stable_fraction_does_not_fall(quick_run):
    """Under the default chemistry P(eps) of the dual-crosslinked sample hardly moves
    during the pull (0.800 -> 0.789 on 12x15, docs/reproduction.md): the model does not
    reproduce this claim, and the report says so. Its check must be there and read
    "no"; a "yes" means the committed report is out of date."""
    c = _claim(quick_run, "P(eps) falls")
    assert c["holds"] is False, (c["claim"], c["measured"])


@pytest.mark.slow
def test_quick_dual_crosslinked_sample_fractures_later(quick_run):
    """The quick design's paired stretch (8x10 at 2e-3 d/tau_bond, fast preset): P = 0.8
    fractures later than P = 1 by more than 3 standard errors of the paired difference."""
    st = io.read_json(quick_run / "stretch" / io.RESULT)
    assert st["units"] == "bond" and st["preset"]["name"] == "fast"
    d = claims.paired_difference(st)
    assert d["n_pairs"] >= publication.QUICK_STRETCH_SEEDS - 2, d
    assert d["mean"] > 3 * d["sem"], d


def test_strength_maximum_reads_fits_and_steps():
    sigma = [0.07, 0.08, 0.09, 0.10]

    def entry(p, sb, ci):
        return {"sigma": sigma, "p_break": p,
                "maximum_likelihood": {"sigma_b": sb, "sigma_b_ci95": ci}}

    step = entry([0, 0, 0, 1], math.nan, [math.nan, math.nan])  # bracket (0.09, 0.10)
    assert claims.sigma_b_interval(step, step["maximum_likelihood"]) == pytest.approx(
        (0.095, 0.09, 0.10))
    low = entry([0, 0.5, 1, 1], 0.080, [0.078, 0.082])
    peak = entry([0, 0, 0, 0.5], 0.110, [0.105, 0.115])

    def claim(per_P):
        return claims.claims({"weibull": {"P": [0.5, 0.8, 1.0], "sigma_b_of_P": {},
                                          "per_P": per_P}})[0]

    assert claim({"0.5": low, "0.8": peak, "1": step})["holds"] is True
    assert claim({"0.5": low, "0.8": low, "1": step})["holds"] is False  # largest at P = 1
    none = entry([0, 0, 0, 0], math.nan, [math.nan, math.nan])
    assert claim({"0.5": low, "0.8": peak, "1": none})["holds"] is None  # undetermined


def test_constant_stress_parts_pool_per_P_and_refit():
    from nanogel_jax.analysis import weibull

    def part(sigma, n_broken, n=8, horizon=10000):
        return {"P": [0.8], "horizon_steps": horizon, "stress_normalisation": "test",
                "per_P": {"0.8": {"sigma": sigma, "n": n, "n_broken": n_broken}}}

    coarse = part([0.08, 0.09, 0.10], [0, 3, 8])
    fine = part([0.09, 0.0925, 0.095], [4, 5, 7])
    assert claims.pooled_weibull({"weibull": coarse}) is coarse
    wb = claims.pooled_weibull({"weibull": coarse, "weibull_fine": fine})
    e = wb["per_P"]["0.8"]
    assert e["sigma"] == [0.08, 0.09, 0.0925, 0.095, 0.10]
    assert e["n_broken"] == [0, 7, 5, 7, 8] and e["n"] == [8, 16, 8, 8, 8]
    assert e["p_break"] == pytest.approx([0, 7 / 16, 5 / 8, 7 / 8, 1])
    direct = weibull.fit_maximum_likelihood(e["sigma"], [0, 7, 5, 7, 8], [8, 16, 8, 8, 8])
    assert e["maximum_likelihood"]["sigma_b"] == pytest.approx(direct["sigma_b"])
    assert 0.09 < wb["sigma_b_of_P"]["sigma_b"][0] < 0.095
    assert wb["parts"] == ["weibull", "weibull_fine"]
    with pytest.raises(ValueError, match="horizon_steps"):
        claims.pooled_weibull({"weibull": coarse, "weibull_fine": part([0.09], [4],
                                                                        horizon=5000)})
