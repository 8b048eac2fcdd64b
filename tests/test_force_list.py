"""The force list: the step sums the forces over the slots that can exert one (connected
or once bonded), a list rebuilt at every refresh and whenever a pair bonds for the first
time, and its forces are those of the whole table bit for bit."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nanogel_jax as ng
from nanogel_jax import capacity, checkpoint, incident, potentials, simulate
from nanogel_jax.state import FORCE_LIST_FIELDS, FORCE_LIST_OVERFLOW


def _consistent(bonds):
    """The list holds exactly the slots that exert a force, in ascending order, and its
    incident lists are those of those slots."""
    b = jax.tree_util.tree_map(np.asarray, bonds)
    listed = np.asarray(incident.exerts_force(b))
    np.testing.assert_array_equal(b.listed, listed)
    held = np.flatnonzero(listed)
    np.testing.assert_array_equal(b.force_slot[:len(held)], held)
    assert np.all(b.force_slot[len(held):] == b.i.shape[-1])
    per_node = np.bincount(np.concatenate([b.i[held], b.j[held]]),
                           minlength=b.incident.shape[-1])
    np.testing.assert_array_equal((b.force_incident < b.force_slot.shape[-1]).sum(0),
                                  per_node)


_MODEL = ng.make_model(3, 5, loading="velocity")


def _forces(dtype):
    """Compiled forces of a table and of its force list (each compiled once)."""
    full = jax.jit(lambda x, b: potentials.network_forces(x, b, ng.Params()))
    listed = jax.jit(lambda x, b: potentials.network_forces(
        x, incident.force_table(b), ng.Params()))
    return full, listed


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), broken=st.floats(0.0, 1.0),
       scale=st.sampled_from([0.0, 0.02, 0.1]))
def test_the_force_list_gives_the_forces_of_the_whole_table_bit_for_bit(seed, broken, scale):
    """Any mix of connected, broken (once bonded, repelling) and never-bonded slots, at
    perturbed positions: the forces over the force list equal those over the whole
    table bit for bit, in float32 and float64 (the same non-zero terms are added in the
    same order at every node)."""
    rng = np.random.default_rng(seed)
    for dtype in (jnp.float32, jnp.float64):
        with jax.enable_x64(dtype == jnp.float64):
            state = ng.init_state(_MODEL, 0, dtype)
            b = state.bonds
            occ = np.asarray(b.occupied)
            w = np.asarray(b.weight).copy()
            w[occ & (rng.random(occ.shape) < broken)] = 0.0
            bonds, over = incident.list_forces(b.replace(weight=jnp.asarray(w, dtype)))
            assert not bool(over)
            x = state.positions + scale * jnp.asarray(rng.standard_normal(
                state.positions.shape), dtype)
            full, listed = _forces(dtype)
            np.testing.assert_array_equal(np.asarray(listed(x, bonds)),
                                          np.asarray(full(x, bonds)))


def test_a_prepared_sample_lists_about_half_its_slots():
    model = ng.make_model(4, 6, loading="velocity")
    state = ng.prepare(model, ng.init_state(model, 0), ng.Params(speed=1e-3))
    _consistent(state.bonds)
    n = int(np.sum(np.asarray(state.bonds.listed)))
    assert 0.3 * state.bonds.capacity < n <= model.force_capacity < state.bonds.capacity
    assert model.force_incident_capacity < model.incident_capacity


def test_a_pair_bonding_for_the_first_time_is_listed_by_the_step():
    """Mark a never-bonded pair bonded (as a formation does): the next step rebuilds the
    list, and its forces include the new bond's."""
    model = ng.make_model(2, 4, loading="stress")
    params = ng.Params(stress=0.05, P=0.0)
    state = ng.init_state(model, 0)
    bonds = _with_a_new_bond(state).bonds
    fresh = int(np.flatnonzero(np.asarray(bonds.bonded & ~state.bonds.bonded))[0])
    assert not bool(bonds.listed[fresh])
    step = jax.jit(ng.make_step(model))
    after, _ = step(state.replace(bonds=bonds), params, False)
    assert bool(after.bonds.listed[fresh])
    _consistent(after.bonds)
    # the step moved the nodes with the whole table's forces
    whole = bonds.replace(**dict.fromkeys(FORCE_LIST_FIELDS))
    ref, _ = step(state.replace(bonds=whole), params, False)
    np.testing.assert_allclose(np.asarray(after.positions), np.asarray(ref.positions),
                               rtol=0, atol=1e-6)


def test_a_step_that_fails_after_relisting_keeps_the_list_of_its_start():
    """A step whose events bond a pair for the first time (replayed weights) and whose
    motion then goes non-finite commits only its error bit: its bonds, force list
    included, are those it started with; its batchmate, which does not fail, keeps the
    new bond and lists it (the batch relists as one)."""
    from nanogel_jax.state import NONFINITE_POSITIONS

    model = ng.make_model(2, 4, loading="stress")
    params = ng.Params(stress=0.05, P=0.0)
    start = ng.stack_states([ng.init_state(model, s) for s in range(2)])
    start = start.replace(positions=start.positions.at[0, 3, 2, 0].set(jnp.nan))
    x = jnp.stack([_with_a_new_bond(jax.tree_util.tree_map(jnp.asarray, ng.member(start, k)))
                   .bonds.weight for k in range(2)])
    fresh = np.flatnonzero(np.asarray(x[1] > start.bonds.weight[1]))
    assert len(fresh) == 1 and not bool(start.bonds.listed[1, fresh[0]])
    step = jax.jit(jax.vmap(ng.make_step(model, "replay", batch_axis="batch"),
                            in_axes=(0, None, None, 0), axis_name="batch"))
    after, _ = step(start, params, False, x)
    error = np.asarray(after.error)
    assert error[0] & NONFINITE_POSITIONS and error[1] == 0
    for a, b in zip(jax.tree_util.tree_leaves(ng.member(after, 0).bonds),
                    jax.tree_util.tree_leaves(ng.member(start, 0).bonds), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert bool(after.bonds.listed[1, fresh[0]])
    _consistent(ng.member(after, 1).bonds)


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_runs_keep_the_list_consistent_with_the_slots(integrator):
    """A run in which refreshes and formations happen (stress at P = 0, a batch): after
    every chunk each member's list holds exactly its force-exerting slots, also under
    Euler, whose step does not sum over it (a later run of more stages does)."""
    model = ng.make_model(3, 4, loading="stress", integrator=integrator)
    params = ng.Params(stress=0.1, P=0.0)
    state = ng.stack_states([ng.init_state(model, s) for s in range(3)])
    for _ in range(3):
        state, _ = ng.run(model, state, params, 300)
        assert np.all(np.asarray(state.error) == 0)
        for k in range(3):
            _consistent(ng.member(state, k).bonds)


@pytest.mark.parametrize("integrator,uses_list", [
    ("euler", False), pytest.param("heun", True, marks=pytest.mark.slow), ("rk4", True)])
def test_the_list_is_summed_over_from_two_stages_on(integrator, uses_list):
    """A list emptied by hand (every entry padding) takes the inter-unit forces out of
    a step that sums over it; an Euler step, which sums over the whole table, moves the
    nodes as with the true list, bit for bit."""
    model = _MODEL.replace(integrator=integrator)
    params = ng.Params(speed=0.01)
    state = ng.prepare(model, ng.init_state(model, 1), params)
    b = state.bonds
    empty = state.replace(bonds=b.replace(force_slot=jnp.full_like(b.force_slot,
                                                                   b.i.shape[-1])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = ng.run(model, state, params, 1)[0].positions
        e = ng.run(model, empty, params, 1)[0].positions
    assert np.array_equal(np.asarray(a), np.asarray(e)) != uses_list


def _with_a_new_bond(state):
    """``state`` with its first never-bonded pair bonded (as a formation leaves it)."""
    b = state.bonds
    fresh = int(np.flatnonzero(np.asarray(b.occupied & ~b.bonded))[0])
    return state.replace(bonds=b.replace(weight=b.weight.at[fresh].set(1.0),
                                         bonded=b.bonded.at[fresh].set(True)))


@pytest.mark.slow
def test_a_full_force_list_grows_and_the_run_goes_on(x64):
    """A list with no spare entry overflows when a pair bonds for the first time; the
    driver grows it and the run has the events and (to rounding) the positions of a run
    with room to spare."""
    base = ng.make_model(2, 4, loading="stress")
    params = ng.Params(stress=0.05, P=0.0).astype(jnp.float64)
    first = ng.init_state(base, 0, jnp.float64)
    listed = np.asarray(first.bonds.force_slot)
    listed = listed[listed < first.bonds.capacity]
    ends = np.concatenate([np.asarray(first.bonds.i)[listed],
                           np.asarray(first.bonds.j)[listed]])
    tight = base.replace(force_capacity=len(listed),  # no spare entry
                         force_incident_capacity=int(np.bincount(ends).max()))
    big, tb = ng.run(base, _with_a_new_bond(first), params, 600, record_every=100,
                     observables=("n_total",))
    small = _with_a_new_bond(ng.init_state(tight, 0, jnp.float64))
    with pytest.warns(simulate.CapacityWarning, match="force list"):
        grown, ts = ng.run(tight, small, params, 600, record_every=100,
                           observables=("n_total",))
    assert capacity.capacities(grown)[3] > capacity.capacities(small)[3]
    assert int(grown.error) == 0
    np.testing.assert_array_equal(ts.records["n_total"], tb.records["n_total"])
    np.testing.assert_array_equal(np.asarray(grown.bonds.weight), np.asarray(big.bonds.weight))
    np.testing.assert_allclose(np.asarray(grown.positions), np.asarray(big.positions),
                               rtol=0, atol=1e-12)
    _consistent(grown.bonds)


def test_grow_enlarges_a_full_force_list_within_the_table():
    model = ng.make_model(2, 3)
    state = ng.init_state(model, 0)
    grown = capacity.grow(model, state, FORCE_LIST_OVERFLOW)
    C, M, _, F, Mf = capacity.capacities(grown)
    assert F > model.force_capacity or F == C
    assert model.force_incident_capacity < Mf <= M
    _consistent(grown.bonds)


@pytest.mark.parametrize("name", ["force_capacity", "force_incident_capacity"])
@pytest.mark.parametrize("value", [0, -3, 2.5, True])
def test_force_capacities_are_checked(name, value):
    with pytest.raises(ValueError, match=name):
        ng.make_model(2, 3, **{name: value})


@pytest.mark.slow
def test_a_state_file_written_without_the_force_list_is_read_with_it(tmp_path):
    """A state file of format 1 (no force list) loads with the list derived from its
    slots, equal to that of the state it was written from."""
    import json

    model = ng.make_model(3, 4, loading="velocity")
    state = ng.stack_states([ng.init_state(model, s) for s in range(2)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        state, _ = ng.run(model, state, ng.Params(speed=1e-3), 200)
    # format 1 had no position residual either: it loads as zero
    state = state.replace(position_residual=np.zeros_like(state.positions))
    old = state.replace(bonds=state.bonds.replace(**dict.fromkeys(FORCE_LIST_FIELDS)),
                        position_residual=None)
    arrays = checkpoint.state_arrays(model, old)
    header = json.loads(str(arrays["header"]))
    header["format"] = 1
    arrays["header"] = np.array(json.dumps(header))
    path = tmp_path / "old.npz"
    np.savez(path, **arrays)
    loaded = checkpoint.load_state(path, model)
    for a, b in zip(jax.tree_util.tree_leaves(loaded), jax.tree_util.tree_leaves(state),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
