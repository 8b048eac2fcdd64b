"""Bond chemistry per node pair (docs/model.md, "Bond chemistry") and formation under the
valence cap (``kinetics.accept_formations``)."""

import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import candidates, chemistry, draws, incident, kinetics, simulate
from nanogel_jax.scenes.creep import Creep, run_creep
from nanogel_jax.scenes.prepare import prepare
from nanogel_jax.scenes.stretch import Stretch, run_stretch
from nanogel_jax.state import BondTable

DATA = pathlib.Path(__file__).parent / "data"


def _pair_types(bonds):
    """``{(i, j): labile}`` of the occupied slots of one realisation."""
    occ = np.asarray(bonds.occupied)
    i, j, lab = (np.asarray(x)[occ] for x in (bonds.i, bonds.j, bonds.labile))
    return {(int(a), int(b)): bool(c) for a, b, c in zip(i, j, lab, strict=True)}


def _expected_types(model, state, P):
    """The types ``chemistry.pair_stable`` gives the occupied pairs of ``state``."""
    b = state.bonds
    stable = chemistry.pair_stable(state.key, b.i, b.j, model.topology.n_perimeter, P,
                                   b.weight.dtype)
    occ = np.asarray(b.occupied)
    return {(int(a), int(c)): not bool(s) for a, c, s in
            zip(np.asarray(b.i)[occ], np.asarray(b.j)[occ], np.asarray(stable)[occ], strict=True)}


def test_chemistry_is_validated():
    with pytest.raises(ValueError, match="chemistry"):
        ng.make_model(3, 4, chemistry="some")


def test_labile_fraction_of_pairs_is_one_minus_P():
    """Every slot (bond, broken bond, candidate) is labile with probability 1 - P: the
    pooled fraction over 16 seeds lies within 4 binomial standard errors of 1 - P."""
    model = ng.make_model(5, 10)
    for P in (0.3, 0.8):
        params = ng.Params(P=P)
        state = ng.stack_states([ng.init_state(model, s) for s in range(16)])
        state = prepare(model, state, params, n_equilibrate=20, notch=False)
        occ = np.asarray(state.bonds.occupied)
        n = occ.sum()
        frac = np.asarray(state.bonds.labile)[occ].mean()
        sem = np.sqrt(P * (1 - P) / n)
        assert abs(frac - (1 - P)) < 4 * sem, (P, frac, n)
        # connected and never-bonded slots are typed alike (not only the bonds)
        conn = np.asarray(state.bonds.connected())
        assert np.asarray(state.bonds.labile)[occ & ~conn].mean() == pytest.approx(
            1 - P, abs=4 * np.sqrt(P * (1 - P) / (occ & ~conn).sum()))


@pytest.mark.slow  # 30-35 s on 2 cores
def test_all_stable_sample_never_gains_a_bond():
    """Under chemistry="pair" a P = 1 sample pulled slowly only loses bonds: N_total never
    rises and N_labile stays 0. Under "any" the same pull forms labile bonds (and the
    all-stable sample heals). Euler, dt = 0.04: a probe of the two readings, whose
    difference is qualitative (0 against 4-8 labile bonds on this sample)."""
    gained = {}
    for chem in ("pair", "any"):
        model = ng.make_model(4, 5, loading="velocity", chemistry=chem, integrator="euler")
        params = ng.Params(P=1.0, dt=0.04)
        state = ng.stack_states([ng.init_state(model, s) for s in (0,)])
        state = prepare(model, state, params, n_equilibrate=100, notch=False)
        assert np.all(np.asarray(ng.bond_counts(state.bonds)["labile"]) == 0)
        _, rec, _ = run_stretch(model, state, params, Stretch(
            speed=3e-4, units="intra", max_strain=0.3), snapshot_member=None)
        n_total, n_labile = rec["n_total"], rec["n_labile"]
        assert np.isfinite(rec["fracture_strain"]).all()
        gained[chem] = (int(n_labile.max()), int(np.diff(n_total, axis=1).max()))
    assert gained["pair"][0] == 0 and gained["pair"][1] <= 0, gained
    assert gained["any"][0] > 0, gained


@pytest.mark.slow  # 25-50 s on 2 cores
def test_refreshed_pair_chemistry_is_the_same_however_run():
    """The type of every pair the refresh inserts is the draw of the pair itself: the same
    in a single run, a batch, a chunked run and a run resumed from its saved state."""
    model = ng.make_model(4, 5, loading="velocity")
    params = ng.Params(P=0.6, speed=2e-2)
    state = prepare(model, ng.init_state(model, 3), params, n_equilibrate=50, notch=False)
    before = set(_pair_types(state.bonds))
    n = 2000
    single, _ = simulate.run(model, state, params, n)
    new_pairs = set(_pair_types(single.bonds)) - before
    assert len(new_pairs) >= 5  # the pull brought pairs into range
    assert _pair_types(single.bonds) == _expected_types(model, single, 0.6)

    other = prepare(model, ng.init_state(model, 4), params, n_equilibrate=50, notch=False)
    batch, _ = simulate.run(model, ng.stack_states([other, state]), params, n)
    member = jax.tree_util.tree_map(lambda x: x[1], batch)
    chunked, _ = simulate.run(model, state, params, n, record_every=250, chunk_steps=500)
    half, _ = simulate.run(model, state, params, n // 2)
    resumed, _ = simulate.run(model, simulate_state_roundtrip(half), params, n // 2)
    for st in (member, chunked, resumed):
        assert _pair_types(st.bonds) == _pair_types(single.bonds)
        np.testing.assert_array_equal(np.asarray(st.positions), np.asarray(single.positions))


def simulate_state_roundtrip(state):
    """The state as a resumed run gets it back: through numpy and back to device arrays."""
    return jax.tree_util.tree_map(jnp.asarray, ng.state.to_numpy(state))


@pytest.mark.slow  # 25-50 s on 2 cores
def test_any_reading_reproduces_pinned_numbers(x64):
    """chemistry="any" gives, bit for bit, the numbers the engine gave before the per-pair
    chemistry existed (tests/data/any_chemistry_reference.json): a 5x10 stretch to
    fracture and a constant-stress run, three seeds, float64."""
    ref = json.loads((DATA / "any_chemistry_reference.json").read_text())
    seeds = [0, 1, 2]
    model = ng.make_model(5, 10, loading="velocity", chemistry="any")
    params = ng.Params(P=0.8).astype(jnp.float64)
    st = ng.stack_states([ng.init_state(model, s, jnp.float64) for s in seeds])
    st = prepare(model, st, params)
    # the reference pulled every member until all had fractured
    _, rec, _ = run_stretch(model, st, params, Stretch(
        speed=5e-3, units="intra", max_strain=0.3, keep_fractured=True), snapshot_member=None)
    for k in ("fracture_strain", "n_total", "n_stable", "n_labile", "stress"):
        np.testing.assert_array_equal(np.asarray(rec[k]), np.asarray(ref["stretch"][k]), k)

    model = ng.make_model(5, 10, loading="stress", chemistry="any")
    params = ng.Params(P=0.8, stress=0.2).astype(jnp.float64)
    st = ng.stack_states([ng.init_state(model, s, jnp.float64) for s in seeds])
    st = prepare(model, st, params)
    res = run_creep(model, st, params, Creep(horizon=4000))
    for k in ("broken", "fracture_step", "fracture_time"):
        np.testing.assert_array_equal(np.asarray(res[k]), np.asarray(ref["creep"][k]), k)


# --- formation under the valence cap ----------------------------------------------------


def _table(i, j, connected, n_nodes, incident_capacity=4):
    i, j = jnp.asarray(i, jnp.int32), jnp.asarray(j, jnp.int32)
    occ = jnp.ones(i.shape[0], bool)
    inc, sign, ri, rj, over = incident.incident_lists(i, j, occ, n_nodes, incident_capacity)
    assert not bool(over)
    w = jnp.asarray(connected, jnp.float32)
    return BondTable(i=i, j=j, occupied=occ, weight=w, labile=occ, bonded=w > 0,
                     incident=inc, incident_sign=sign, rank_i=ri, rank_j=rj)


@pytest.mark.parametrize("order", ["full partner first", "free partner first"])
def test_full_partner_does_not_block_a_valid_pair(order):
    """Cap 1: node 1 is full (bonded to 3); node 0 proposes to 1 and to 2. The 0-2 pair
    forms whichever comes first in node 0's list (a refused proposal uses up nothing)."""
    pairs = [(1, 3), (0, 1), (0, 2)] if order == "full partner first" else \
        [(1, 3), (0, 2), (0, 1)]
    b = _table([p[0] for p in pairs], [p[1] for p in pairs], [1, 0, 0], 4)
    proposed = jnp.array([False, True, True])
    ok = np.asarray(kinetics.accept_formations(proposed, b.connected(), b, 1, None))
    formed = {pairs[s] for s in np.nonzero(ok)[0]}
    assert formed == {(0, 2)}


def test_cycle_of_proposals_forms_a_bond():
    """Cap 1 on a triangle, every pair proposing: exactly one bond forms in one step
    (list order alone would let each node wait for a different partner for ever)."""
    b = _table([0, 1, 0], [1, 2, 2], [0, 0, 0], 3)
    for step in range(10):
        prio = kinetics.formation_priority(jax.random.PRNGKey(0), step, 3)
        ok = np.asarray(kinetics.accept_formations(jnp.ones(3, bool), b.connected(), b, 1,
                                                   prio))
        assert ok.sum() == 1


@pytest.mark.slow
def test_dense_formation_fills_every_valence():
    """A compressed lattice with every proposal firing (huge reform rate, no rupture) and
    the tight cap of 2: within a few steps no pair is left with free valence at both ends,
    and no node exceeds the cap."""
    model = ng.make_model(3, 4, intra_counts=True)
    cap = model.topology.inter_valence
    assert cap == 2
    state = ng.init_state(model, 0)
    centre = state.positions.mean(axis=(0, 1))
    squeezed = centre + 0.9 * (state.positions - centre)
    bonds, _, err = candidates.refresh(state.bonds, state.neighbours, squeezed, state.notch,
                                       model.r_keep)
    assert int(err) == 0
    bonds = bonds.replace(weight=jnp.zeros_like(bonds.weight), bonded=bonds.occupied)
    params = ng.Params(reform_labile=1e30, U0_labile=1e6, kT=10.0)  # every p_form = 1
    r = ng.potentials.slot_components(squeezed, bonds)[2]
    inside = np.asarray(bonds.occupied & (r < params.r_cut))
    Np = model.topology.n_perimeter
    key = jax.random.PRNGKey(1)
    for step in range(6):
        u = draws.uniform(key, step, r.shape[0], r.dtype)
        bonds, _ = kinetics.kinetics_step(bonds, r, u, params, inter_valence=cap,
                                          priority=kinetics.formation_priority(
                                              key, step, r.shape[0]))
    conn = np.asarray(bonds.connected())
    degree = np.bincount(np.asarray(bonds.i)[conn], minlength=Np) + np.bincount(
        np.asarray(bonds.j)[conn], minlength=Np)
    assert degree.max() <= cap
    free = degree < cap
    i, j = np.asarray(bonds.i), np.asarray(bonds.j)
    left = inside & ~conn & free[i] & free[j]
    assert conn.sum() > 0 and not left.any(), int(left.sum())
