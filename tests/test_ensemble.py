"""Ensembles: members, bad input, memory budget, chunking, resume, compaction, batchings.

All on a 3x5 sample under constant stress (sigma = 0.5 kappa fractures most
realisations within 600 steps), with few distinct batch shapes so that few
programs compile.
"""

import math
import warnings

import jax
import numpy as np
import pytest
from scipy import stats

import nanogel_jax as ng
from nanogel_jax import ensemble, io, simulate

N_STEPS, EVERY, N_EQ = 600, 50, 20
OBS = ("strain", "n_total")


@pytest.fixture(scope="module")
def scene():
    return ng.make_model(3, 5, loading="stress"), ng.Params(stress=0.5)


def _run(scene, n_steps=N_STEPS, **kw):
    model, params = scene
    options = dict(record_every=EVERY, observables=OBS, n_equilibrate=N_EQ)
    options.update(kw)
    return ensemble.run_ensemble(model, params, n_steps, **options)


def _same(a, b):
    np.testing.assert_array_equal(a.stop_step, b.stop_step)
    for k in a.records:
        np.testing.assert_array_equal(a.records[k], b.records[k])


def test_members_are_the_product_seeds_outermost():
    m = ensemble.members([3, 4], {"P": [0.8, 1.0], "stress": [0.1, 0.2, 0.3]})
    assert len(m) == 12
    np.testing.assert_array_equal(m.seeds, np.repeat([3, 4], 6))
    np.testing.assert_array_equal(m.values["P"], np.tile(np.repeat([0.8, 1.0], 3), 2))
    np.testing.assert_array_equal(m.values["stress"], np.tile([0.1, 0.2, 0.3], 4))


def test_bad_input_raises_before_compiling(scene):
    model, params = scene
    before = simulate.trace_count()
    bad = [
        (dict(seeds=[-1]), "seeds"),
        (dict(seeds=[]), "seeds"),
        (dict(seeds=[0], sweep={"stres": [0.1]}), "unknown parameter"),
        (dict(seeds=[0], sweep={"P": [1.5]}), "parameter P"),
        (dict(seeds=[0], batch_size=0), "batch_size"),
        (dict(seeds=[0], batch_size=2, memory_budget=10**9), "not both"),
        (dict(seeds=[0], memory_budget=-5), "memory_budget"),
        (dict(seeds=[0], record_every=70), "multiple of record_every"),
        (dict(seeds=[0], compact_every=75), "compact_every"),
        (dict(seeds=[0], observables=("nope",)), "unknown observable"),
    ]
    for kw, match in bad:
        with pytest.raises(ValueError, match=match):
            ensemble.run_ensemble(model, params, N_STEPS, **{"record_every": EVERY, **kw})
    assert simulate.trace_count() == before


def test_memory_estimate_and_budget(scene):
    model, params = scene
    with pytest.raises(ValueError, match="needs at least 1500 bytes"):
        ensemble.MemoryEstimate(per_realisation=1000, fixed=500).batch_for(1499)
    est = ensemble.estimate_memory(model, params, N_STEPS, EVERY, OBS, "fractured")
    state = ng.init_state(model, 0)
    state_bytes = sum(x.nbytes for x in jax.tree_util.tree_leaves(state))
    # the program takes one state and returns one: at least twice the state per member
    assert est.per_realisation >= 2 * state_bytes
    assert est.fixed >= 0
    need = est.fixed + est.per_realisation
    with pytest.raises(ValueError, match=f"needs at least {need} bytes"):
        _run(scene, seeds=range(8), memory_budget=need - 1)
    assert est.batch_for(est.fixed + 4 * est.per_realisation) == 4


def test_budget_chunks_rerun_and_resume_are_bit_identical(scene, tmp_path):
    model, params = scene
    est = ensemble.estimate_memory(model, params, N_STEPS, EVERY, OBS, "fractured")
    budget = est.fixed + 4 * est.per_realisation + est.per_realisation // 2
    a = _run(scene, seeds=range(8), memory_budget=budget, out=tmp_path / "a")
    assert a.batch_size == 4  # two chunks of four
    assert sorted(p.name for p in (tmp_path / "a" / io.PARTS).iterdir()) == [
        "p0-chunk00000.npz", "p0-chunk00001.npz"]
    assert np.all(a.stop_step[a.stop_step >= 0] % EVERY == 0)
    assert 0 < np.sum(a.stop_step >= 0)  # some fractured, so the stop freezes were exercised
    b = _run(scene, seeds=range(8), batch_size=4, out=tmp_path / "b")
    _same(a, b)
    # interrupted after the first chunk: resume recomputes the second only
    (tmp_path / "b" / io.PARTS / "p0-chunk00001.npz").unlink()
    with pytest.raises(io.RunFolderError):
        _run(scene, seeds=range(8), batch_size=4, out=tmp_path / "b")
    with pytest.raises(io.RunFolderError, match="different options"):
        _run(scene, seeds=range(8), batch_size=8, out=tmp_path / "b", resume=True)
    c = _run(scene, seeds=range(8), batch_size=4, out=tmp_path / "b", resume=True)
    _same(a, c)
    with np.load(tmp_path / "b" / "ensemble.npz") as saved:
        np.testing.assert_array_equal(saved["record_strain"], a.records["strain"])
        np.testing.assert_array_equal(saved["seeds"], np.arange(8))


def test_oversized_batch_is_clamped_with_a_message(scene):
    with pytest.warns(UserWarning, match="larger than the 4 members.*clamped to 4"):
        r = _run(scene, seeds=range(4), batch_size=64)
    assert r.batch_size == 4
    ref = _run(scene, seeds=range(8), batch_size=4)  # its first chunk holds the same four
    np.testing.assert_array_equal(r.stop_step, ref.stop_step[:4])
    for k in OBS:
        np.testing.assert_array_equal(r.records[k], ref.records[k][:4])


@pytest.mark.slow
def test_sweep_values_reach_each_member_without_recompiling(scene):
    r = _run(scene, seeds=[0, 1], sweep={"stress": [0.0, 0.5]}, batch_size=4)
    before = simulate.trace_count()
    r2 = _run(scene, seeds=[0, 1], sweep={"stress": [0.0, 0.45]}, batch_size=4)
    assert simulate.trace_count() == before  # a new sweep point is a new traced value
    unloaded = r.members.values["stress"] == 0.0
    assert np.all(r.stop_step[unloaded] == -1)
    # under load the sample stretches; unloaded it does not (strain after preparation)
    assert np.all(r.records["strain"][~unloaded, -1] > 5 * np.abs(
        r.records["strain"][unloaded, -1]).max())
    np.testing.assert_array_equal(r.records["strain"][unloaded], r2.records["strain"][unloaded])


@pytest.mark.slow
def test_without_a_stop_every_member_runs_every_step(scene):
    """Records in chunks of compact_every are those of one run over all the steps."""
    model, params = scene
    r = _run(scene, seeds=[0, 1], stop=None, compact_every=2 * EVERY)
    state = ng.stack_states([ng.init_state(model, s) for s in (0, 1)])
    state = ng.prepare(model, state, params, n_equilibrate=N_EQ)
    _, traj = simulate.run(model, state, params, N_STEPS, record_every=EVERY,
                           observables=OBS)
    assert r.records["strain"].shape == (2, N_STEPS // EVERY)
    for k in OBS:
        np.testing.assert_array_equal(r.records[k], traj.records[k])
    assert np.all(np.diff(r.records["strain"], axis=1) != 0)  # loaded to the last record


@pytest.mark.slow
def test_compaction_drops_finished_members_without_changing_them(scene, monkeypatch):
    # four loads fracture at different times, so the batch shrinks 4 -> 2 -> 1
    kw = dict(seeds=[0], sweep={"stress": [0.35, 0.45, 0.55, 0.7]}, batch_size=4,
              n_steps=1000)
    full = _run(scene, compact_every=1000, **kw)
    sizes, run = [], simulate.run

    def spy(model, state, *args, **kwargs):
        sizes.append(int(np.shape(state.step)[0]))
        return run(model, state, *args, **kwargs)

    monkeypatch.setattr(simulate, "run", spy)
    compacted = _run(scene, compact_every=100, **kw)
    assert sizes[0] == 4 and {2, 1} <= set(sizes) <= {4, 2, 1}  # the fixed sizes only
    assert np.sum(full.stop_step >= 0) >= 3  # enough fractures for the batch to shrink
    np.testing.assert_array_equal(full.stop_step, compacted.stop_step)
    for k in OBS:
        np.testing.assert_array_equal(compacted.records[k], full.records[k])  # bit for bit
    # frozen members repeat their value at the stop
    done = full.stop_step >= 0
    k_stop = full.stop_step[done] // EVERY - 1
    np.testing.assert_array_equal(full.at_stop("strain")[done],
                                  full.records["strain"][done, k_stop])
    assert np.all(np.isnan(full.at_stop("strain")[~done]))


@pytest.mark.slow
def test_float64_serial_vmapped_chunked_agree_over_1000_steps(scene, x64):
    kw = dict(seeds=range(4), observables=("positions", "n_total"), stop=None,
              n_steps=1000, record_every=100)
    runs = [_run(scene, batch_size=b, **kw) for b in (1, 2, 4)]  # serial, chunked, vmapped
    for r in runs[:2]:
        np.testing.assert_array_equal(r.records["n_total"], runs[2].records["n_total"])
        np.testing.assert_allclose(r.records["positions"], runs[2].records["positions"],
                                   rtol=1e-12, atol=0)
    assert runs[2].records["positions"].dtype == np.float64


@pytest.mark.slow
def test_fracture_time_distributions_of_64_agree_across_batchings(scene):
    """Two-sample Kolmogorov-Smirnov test at alpha = 6.3e-5 (about 4 sigma): the fracture
    times of 64 realisations, serial against vmapped against chunked with compaction.
    Each set holds different seeds, so the test compares distributions, not copies."""
    kw = dict(observables=("strain",), n_steps=2000, record_every=10)
    serial = _run(scene, seeds=range(0, 64), batch_size=1, compact_every=2000, **kw)
    vmapped = _run(scene, seeds=range(64, 128), batch_size=64, compact_every=2000, **kw)
    chunked = _run(scene, seeds=range(128, 192), batch_size=16, **kw)
    alpha = 6.3e-5
    d_crit = math.sqrt(-math.log(alpha / 2) / 2) * math.sqrt(2 / 64)
    times = [np.where(r.stop_step >= 0, r.stop_step, 10**9) for r in (serial, vmapped, chunked)]
    assert all(np.mean(t < 10**9) > 0.5 for t in times)
    for x, y in ((0, 1), (0, 2), (1, 2)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = stats.ks_2samp(times[x], times[y]).statistic
        assert d < d_crit, (x, y, d, d_crit)
