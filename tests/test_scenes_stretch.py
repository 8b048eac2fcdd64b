"""Constant-velocity stretch: small-strain modulus against a linear solve; fracture strain."""

import dataclasses
import math
import re

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import nanogel_jax as ng
from nanogel_jax.params import LSM_A
from nanogel_jax.scenes.stretch import (
    Stretch,
    confirmation_record,
    fracture_strain,
    run_stretch,
)


def _springs(model, state, params):
    """All springs of the network as (node a, node b, U'(r), U''(r)) from the topology."""
    pos = np.asarray(state.positions, float).reshape(-1, 2)
    U = model.topology.n_units
    a, b, kap, kind = [], [], [], []
    for u in range(U):
        for k in range(1, 7):
            a += [7 * u, 7 * u + k]
            b += [7 * u + k, 7 * u + k % 6 + 1]
            kap += [float(params.kappa)] * 2
            kind += ["lsm", "lsm"]
    bd = state.bonds
    i, j = np.asarray(bd.i), np.asarray(bd.j)
    conn = np.asarray(bd.connected())
    rep = np.asarray(bd.occupied) & np.asarray(bd.bonded) & ~conn

    def node(p):
        return 7 * (p // 6) + p % 6 + 1

    for s in np.nonzero(conn | rep)[0]:
        r = np.linalg.norm(pos[node(j[s])] - pos[node(i[s])])
        if r < float(params.r_cut):
            a.append(node(i[s]))
            b.append(node(j[s]))
            kap.append(float(params.kappa_inter))
            kind.append("lsm" if conn[s] else "rep")
    a, b, kap = np.array(a), np.array(b), np.array(kap)
    d = pos[b] - pos[a]
    r = np.linalg.norm(d, axis=1)
    lsm = np.array([k == "lsm" for k in kind])
    du = np.where(lsm, kap * (r - LSM_A / (2 * r**2)), -kap * LSM_A / (2 * r**2))
    d2u = np.where(lsm, kap * (1 + LSM_A / r**3), kap * LSM_A / r**3)
    return pos, a, b, d / r[:, None], r, du, d2u


def _stiffness(model, state, params):
    r"""Hessian of the network energy, :math:`K = \sum U'' nn^T + (U'/r)(I - nn^T)` per pair,
    and the residual force at ``state`` (numpy, independent of the jax force code)."""
    pos, a, b, n, r, du, d2u = _springs(model, state, params)
    N = len(pos)
    force = np.zeros((N, 2))
    np.add.at(force, a, du[:, None] * n)
    np.add.at(force, b, -du[:, None] * n)
    nn = n[:, :, None] * n[:, None, :]
    blocks = d2u[:, None, None] * nn + (du / r)[:, None, None] * (np.eye(2) - nn)
    rows, cols, vals = [], [], []
    for p, q, sgn in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
        for x in range(2):
            for y in range(2):
                rows.append(2 * p + x)
                cols.append(2 * q + y)
                vals.append(sgn * blocks[:, x, y])
    K = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(2 * N, 2 * N))
    return K, force


def _linear_modulus(model, state, params):
    r""":math:`d\sigma/d\varepsilon` of the linearised network with both edges clamped."""
    t = model.topology
    K, _ = _stiffness(model, state, params)
    left = np.repeat(t.left_edge.reshape(-1), 2)
    right = np.repeat(t.right_edge.reshape(-1), 2)
    clamped = left | right
    u_c = np.zeros(clamped.sum())
    xdof = np.tile([True, False], t.n_nodes)
    u_c[(left & xdof)[clamped]] = -1.0  # left edge moved by delta = 1 along -x
    Kff = K[~clamped][:, ~clamped]
    Kfc = K[~clamped][:, clamped]
    u = np.zeros(2 * t.n_nodes)
    u[clamped] = u_c
    u[~clamped] = spla.spsolve(Kff.tocsc(), -Kfc @ u_c)
    reaction = K @ u  # = minus the change of the network force
    return t.length0 * reaction[right & xdof].sum() / t.height0


def test_small_strain_slope_is_the_linear_modulus(x64):
    free = ng.make_model(2, 3, kinetics=False)
    params = ng.Params(speed=1e-4)
    state = ng.prepare(free, ng.init_state(free, 0), params, n_equilibrate=20_000, notch=False)
    _, residual = _stiffness(free, state, params)
    assert np.abs(residual).max() < 1e-8  # relaxed: the linearisation point is an equilibrium
    E = _linear_modulus(free, state, params)
    assert E > 0
    pull = free.replace(loading="velocity")
    _, traj = ng.run(pull, state, params, 20_000, record_every=500,
                     observables=("strain", "stress"))
    eps, sig = traj.records["strain"][20:], traj.records["stress"][20:]  # after the transient
    slope, _ = np.polyfit(eps, sig, 1)
    assert eps[-1] < 6e-3
    np.testing.assert_allclose(slope, E, rtol=0.02)


def test_fracture_strain_from_records():
    strain = np.linspace(0, 0.1, 11)[None].repeat(3, 0)
    fr = np.zeros((3, 11), bool)
    fr[0, 4:] = True  # fractured at 0.04 for good
    fr[1, 2:4] = True  # disconnected briefly, healed: intact at the end
    fr[2, 9:] = True  # fractured at 0.09, not yet confirmed over 0.02
    out = fracture_strain(strain, fr, confirm_strain=0.02)
    np.testing.assert_allclose(out[0], 0.04)
    assert np.isnan(out[1]) and np.isnan(out[2])


def test_a_fracture_is_confirmed_at_the_first_record_that_gives_its_strain():
    """The record at which a member leaves the pull is the first from which its fracture
    strain, read from the records so far, is a number: random disconnection sequences."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        n = 14
        strain = np.cumsum(rng.uniform(0.001, 0.01, (1, n)), axis=1)
        fr = rng.random((1, n)) < rng.uniform(0.2, 0.9)
        k = confirmation_record(strain, fr, 0.02)[0]
        so_far = [fracture_strain(strain[:, :j + 1], fr[:, :j + 1], 0.02)[0] for j in range(n)]
        finite = np.flatnonzero(np.isfinite(so_far))
        assert k == (finite[0] if finite.size else -1)
        if k >= 0:  # its records frozen after k give the same fracture strain
            frozen = np.where(np.arange(n) > k, strain[0, k], strain[0])[None]
            fr_frozen = np.where(np.arange(n) > k, fr[0, k], fr[0])[None]
            assert fracture_strain(frozen, fr_frozen, 0.02)[0] == so_far[k]


def _half_cut(model, params):
    """Four prepared 2x3 realisations, the first two cut through (they fracture at once),
    the last two whole (they outlast a short pull)."""
    import jax
    from test_scenes_fracture import _batch, _cut_column

    state = _batch(model, params, [0, 1, 2, 3])
    cut = _cut_column(model, state, column=0)
    return jax.tree_util.tree_map(lambda c, w: np.concatenate([np.asarray(c)[:2],
                                                               np.asarray(w)[2:]]), cut, state)


@pytest.mark.slow
def test_a_fractured_realisation_leaves_the_pull_with_the_numbers_it_had(monkeypatch):
    """Once its fracture is confirmed a member leaves the pull and the batch shrinks
    (B = 4 -> 2); every record up to its confirmation, and every record of the members
    still pulled, is bit for bit that of the pull that keeps every member
    (``keep_fractured``); its later records repeat the confirming one."""
    from nanogel_jax import simulate

    model = ng.make_model(2, 3, loading="velocity", reform=False)
    params = ng.Params(P=jnp_f([1.0, 0.8, 1.0, 0.8]))
    state = _half_cut(model, params)
    config = Stretch(speed=1e-2, units="intra", max_strain=0.06, record_strain=0.002,
                     chunk_records=3, confirm_strain=0.006)
    sizes, run = [], simulate.run

    def counted(model, state, params, n, **kw):
        sizes.append(int(np.shape(state.step)[0]))
        return run(model, state, params, n, **kw)

    monkeypatch.setattr(simulate, "run", counted)
    _, left, _ = run_stretch(model, state, params, config, snapshot_member=None)
    assert sizes[0] == 4 and sizes[-1] == 2 and sorted(sizes, reverse=True) == sizes
    sizes.clear()
    _, kept, _ = run_stretch(model, state, params,
                             dataclasses.replace(config, keep_fractured=True),
                             snapshot_member=None)
    assert set(sizes) == {4}
    np.testing.assert_array_equal(left["fracture_strain"], kept["fracture_strain"])
    assert np.all(np.isfinite(left["fracture_strain"][:2]))
    assert np.all(np.isnan(left["fracture_strain"][2:]))
    n_rec = left["strain"].shape[1]
    assert kept["strain"].shape[1] == n_rec
    pulled = left["pulled_records"]
    assert np.all(pulled[:2] < 6) and np.all(pulled[2:] == n_rec)
    k = confirmation_record(kept["strain"], kept["fractured"], config.confirm_strain)
    np.testing.assert_array_equal(pulled[:2], k[:2] + 1)
    from nanogel_jax.scenes.stretch import RECORDED

    for name in RECORDED:
        for m in range(4):
            np.testing.assert_array_equal(left[name][m, :pulled[m]], kept[name][m, :pulled[m]],
                                          f"{name} of member {m}")
            np.testing.assert_array_equal(left[name][m, pulled[m]:],
                                          np.repeat(left[name][m, pulled[m] - 1:pulled[m]],
                                                    n_rec - pulled[m], axis=0))


def test_a_pull_resumed_after_its_batch_shrank_has_the_same_numbers(tmp_path):
    """The checkpoint of a compacted pull (its rows and their members) resumes it with
    the records of the uninterrupted pull, bit for bit."""
    from nanogel_jax.scenes.stretch import load_checkpoint, save_checkpoint

    model = ng.make_model(2, 3, loading="velocity", reform=False)
    params = ng.Params(P=jnp_f([1.0, 0.8, 1.0, 0.8]))
    state = _half_cut(model, params)
    config = Stretch(speed=1e-2, units="intra", max_strain=0.06, record_strain=0.002,
                     chunk_records=3, confirm_strain=0.006)
    written = []

    def on_chunk(state, records, done, rows):
        path = tmp_path / f"checkpoint{len(written)}.npz"
        save_checkpoint(path, model, state, records, done, rows)
        written.append((path, len(rows)))

    _, whole, _ = run_stretch(model, state, params, config, snapshot_member=None,
                              on_chunk=on_chunk)
    path = next(p for p, n in written if n == 2)  # after the batch shrank to two rows
    resumed_state, *start = load_checkpoint(path, model, state.positions.dtype)
    _, resumed, _ = run_stretch(model, resumed_state, params, config, snapshot_member=None,
                                start=start)
    assert whole.keys() == resumed.keys()
    for name, r in whole.items():
        np.testing.assert_array_equal(r, resumed[name], name)


def jnp_f(values):
    return np.asarray(values, np.float32)


class _Bar:
    """Counts what a scene reports to its progress bar (tqdm's ``update``)."""

    def __init__(self):
        self.n = 0

    def update(self, n):
        self.n += n


def test_stretch_of_a_cut_sample_stops_at_once():
    from test_scenes_fracture import _batch, _cut_column

    model = ng.make_model(2, 3, loading="velocity", reform=False)
    params = ng.Params(P=1.0)
    state = _cut_column(model, _batch(model, params, [0, 1]), column=0)
    config = Stretch(speed=1e-2, units="intra", max_strain=0.2, record_strain=0.002,
                     chunk_records=5, confirm_strain=0.006)
    bar = _Bar()
    _, rec, snaps = run_stretch(model, state, params, config, progress=bar)
    np.testing.assert_allclose(rec["fracture_strain"], rec["strain"][:, 0], rtol=1e-6)
    assert rec["strain"].shape[1] == 5  # one chunk: the batch stopped early
    assert len(snaps) == 1
    # the progress bar's horizon is the pull's own, and it ends full when all fracture
    assert bar.n == config.max_steps(model, params)
    with pytest.raises(ValueError, match="speed must be a finite number > 0"):
        dataclasses.replace(config, speed=0.0)
    # the speed has one home: a different params.speed is refused, not overridden
    with pytest.raises(ValueError, match="Stretch.speed"):
        run_stretch(model, state, params.replace(speed=2e-2), config)


@pytest.mark.parametrize("values, words", [
    ({"max_strain": math.inf}, "max_strain must be a finite number > 0"),
    ({"record_strain": 0.0}, "record_strain must be a finite number > 0"),
    ({"record_strain": 0.1, "max_strain": 0.05}, "record_strain (0.1) must not exceed"),
    ({"confirm_strain": 0.05, "max_strain": 0.05}, "confirm_strain (0.05) must be below"),
    ({"chunk_records": 0}, "chunk_records must be an integer >= 1"),
])
def test_stretch_configuration_refuses_what_gives_no_fracture_strain(values, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        Stretch(**values)


def test_pull_warnings_name_a_drag_dominated_never_tense_or_fallen_apart_pull():
    from nanogel_jax.scenes.stretch import pull_warnings

    stress = np.array([-0.2, 0.0, 0.5, 1.0, 0.3])
    strain = np.array([0.002, 0.004, 0.006, 0.008, 0.01])
    quiet = {"stress_mean": stress, "drag_stress_mean": np.full(5, 0.1),
             "peak_stress": np.array([1.0, 0.9]), "strain": strain,
             "fracture_strain": np.array([0.006, np.nan])}
    assert pull_warnings(quiet) == []
    # drag 0.6 of the peak before it: drag-dominated; after the peak it does not count
    loud = dict(quiet, drag_stress_mean=np.array([0.1, 0.6, 0.2, 0.2, 0.9]))
    (w,) = pull_warnings(loud)
    assert "drag-dominated" in w and "0.60 of the peak" in w
    assert pull_warnings(dict(quiet, drag_stress_mean=np.array([0.1, 0.2, 0.2, 0.2, 0.9]))) == []
    never = dict(quiet, stress_mean=-np.abs(stress), peak_stress=np.array([-0.1, -0.2]))
    (w,) = pull_warnings(never)
    assert "never becomes positive" in w
    (w,) = pull_warnings(dict(quiet, fracture_strain=np.array([0.004, 0.002])))
    assert "1 of 2 realisation(s) [1] were disconnected at the first record (strain " \
           "0.002)" in w and "--kT" in w


def test_the_peak_stress_is_read_before_the_fracture():
    """A member's peak is the largest stress up to its fracture strain: the recoil read
    after the disconnection never counts; an unfractured member's is over all records."""
    from nanogel_jax.scenes.stretch import peak_before_fracture

    records = {"strain": np.tile([0.01, 0.02, 0.03, 0.04], (3, 1)),
               "stress": np.array([[0.1, 0.3, 0.0, 0.5],   # recoil 0.5 after eps_b = 0.02
                                   [0.1, 0.3, 0.2, 0.5],   # not fractured
                                   [0.2, 0.1, 0.4, 0.6]]),  # fractured at the first record
               "fracture_strain": np.array([0.02, np.nan, 0.01])}
    peak, i = peak_before_fracture(records)
    np.testing.assert_array_equal(peak, [0.3, 0.5, 0.2])
    np.testing.assert_array_equal(i, [1, 3, 0])


@pytest.mark.slow  # 25-50 s on 2 cores
def test_the_records_do_not_depend_on_the_chunk_length():
    """--frame-every sets the chunk of the pull (frames, progress, early stop): every
    record and the fracture strains are the same bit for bit whatever its length."""
    from test_scenes_fracture import _batch

    model = ng.make_model(2, 3, loading="velocity")
    params = ng.Params(P=0.8)
    state = _batch(model, params, [0, 1])
    runs = [run_stretch(model, state, params, Stretch(speed=1e-2, units="intra",
                                                       max_strain=0.2, chunk_records=k))
            for k in (2, 5)]
    (_, a, snaps_a), (_, b, snaps_b) = runs
    assert len(snaps_a) > len(snaps_b)  # more frames with shorter chunks
    n = min(a["strain"].shape[1], b["strain"].shape[1])
    for key in ("strain", "stress", "n_total", "n_labile"):
        np.testing.assert_array_equal(a[key][:, :n], b[key][:, :n], key)
    np.testing.assert_array_equal(a["fracture_strain"], b["fracture_strain"])
