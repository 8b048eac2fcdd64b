import itertools
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import capacity, simulate
from nanogel_jax.state import NEIGHBOUR_OVERFLOW, NONFINITE_POSITIONS, SLOT_OVERFLOW

OBS = ("n_total", "n_labile", "energy")


@pytest.fixture(scope="module")
def small():
    """An unprepared 3x5 sample under stress: its over-stretched initial bonds break and
    labile ones reform during the first few hundred steps, so runs contain events."""
    model = ng.make_model(3, 5, loading="stress")
    params = ng.Params(P=0.5, stress=0.02)
    return model, params, ng.init_state(model, 1)


def _leaves_equal(a, b):
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b),
                               strict=True))


def test_same_seed_bit_identical_and_chunking(small):
    model, params, state = small
    a, ta = ng.run(model, state, params, 600, record_every=50, observables=OBS)
    b, tb = ng.run(model, state, params, 600, record_every=50, observables=OBS)
    c, tc = ng.run(model, state, params, 600, record_every=50, observables=OBS, chunk_steps=150)
    # resumed: two separate calls
    d1, td1 = ng.run(model, state, params, 250, record_every=50, observables=OBS)
    d, td2 = ng.run(model, d1, params, 350, record_every=50, observables=OBS)
    for other, tr in ((b, tb), (c, tc)):
        assert _leaves_equal(a, other)
        for k in OBS:
            np.testing.assert_array_equal(ta.records[k], tr.records[k])
    assert _leaves_equal(a, d)
    np.testing.assert_array_equal(ta.records["energy"],
                                  np.concatenate([td1.records["energy"], td2.records["energy"]]))
    # bonds broke during the run
    assert ta.records["n_total"][-1] < int(np.sum(np.asarray(state.bonds.connected())))


def test_different_seeds_draw_differently():
    model = ng.make_model(3, 5)
    params = ng.Params(P=0.5)
    s0 = ng.prepare(model, ng.init_state(model, 0), params, n_equilibrate=50)
    s1 = ng.prepare(model, ng.init_state(model, 1), params, n_equilibrate=50)
    assert not np.array_equal(np.asarray(s0.bonds.labile), np.asarray(s1.bonds.labile))


def test_stable_fraction_matches_P():
    model = ng.make_model(3, 5)
    for P in (0.3, 0.8):
        params = ng.Params(P=P)
        states = ng.stack_states([ng.init_state(model, s) for s in range(12)])
        prepared = ng.prepare(model, states, params, n_equilibrate=50)
        conn = np.asarray(prepared.bonds.connected())
        stable = conn & ~np.asarray(prepared.bonds.labile)
        n = conn.sum()
        frac = stable.sum() / n
        assert abs(frac - P) < 4 * np.sqrt(P * (1 - P) / n), (frac, P, n)


def test_batched_equals_single(small):
    model, params, state = small
    other = ng.init_state(model, 2)
    batch = ng.stack_states([state, other])
    out, tr = ng.run(model, batch, params, 200, record_every=100, observables=OBS)
    for k, s in enumerate((state, other)):
        single, ts = ng.run(model, s, params, 200, record_every=100, observables=OBS)
        np.testing.assert_array_equal(tr.records["n_total"][k], ts.records["n_total"])
        np.testing.assert_allclose(np.asarray(out.positions[k]), np.asarray(single.positions),
                                   rtol=1e-5, atol=1e-5)


@pytest.mark.slow
def test_a_member_refreshes_when_it_moves_whatever_its_batchmates_do(small):
    """A realisation batched with a faster-moving one (which triggers the candidate
    refresh of the batch) ends bit for bit where it ends batched alone: it takes a new
    table only when it has moved skin/2 itself."""
    model, params, state = small
    other = ng.init_state(model, 2)
    pair = params.replace(stress=jnp.asarray([0.02, 0.3]))
    together, _ = ng.run(model, ng.stack_states([state, other]), pair, 400)
    alone, _ = ng.run(model, ng.stack_states([state]), params.replace(
        stress=jnp.asarray([0.02])), 400)
    first = jax.tree_util.tree_map(lambda x: x[:1], together)
    # the batchmate refreshed at other steps than the member: otherwise this proves nothing
    assert not np.array_equal(np.asarray(together.refreshed_at[1]),
                              np.asarray(together.refreshed_at[0]))
    assert _leaves_equal(first, alone)


def test_a_batch_refreshes_only_its_movers_in_groups(small):
    """The batch refresh (step.make_batch_refresh) refreshes the members that have moved
    skin/2, ``group`` at a time gathered into a batch of their own, in passes, or the
    whole batch where it is no larger than a group. Five members of which three are
    due, groups of eight (the whole batch), four (one pass), two (two) and one (three,
    the default ``step.REFRESH_GROUP``): the due ones take exactly the table a
    single-realisation refresh gives them and the others keep theirs, every leaf bit for
    bit."""
    from nanogel_jax import candidates
    from nanogel_jax.step import make_batch_refresh

    model, params, _ = small
    states = [ng.init_state(model, s) for s in range(5)]
    moved = [True, False, True, True, False]
    # a stretch by 15% moves nodes beyond skin/2 = 0.1 and takes the unbonded pairs at
    # 2 Delta (candidates within r_c + skin = 2.2) out of range
    states = [s.replace(positions=s.positions * (1.15 if m else 1.0) + 0.01 * k)
              for k, (s, m) in enumerate(zip(states, moved, strict=True))]
    batch = ng.stack_states(states)
    axes = jax.tree_util.tree_map(lambda _: None, params)
    outs = [jax.jit(lambda b, g=group: make_batch_refresh(model, axes, group=g)(
        b, params, jnp.asarray(True)))(batch) for group in (8, 4, 2, 1)]
    members = enumerate(zip(states, moved, strict=True))
    for (out, err), (k, (st, m)) in itertools.product(outs, members):
        assert not np.any(np.asarray(err))
        got = jax.tree_util.tree_map(lambda x, k=k: x[k], out)
        if not m:
            assert _leaves_equal(got, st), k
            continue
        bonds, neighbours, e = jax.jit(lambda st: candidates.refresh(
            st.bonds, st.neighbours, st.positions, st.notch, params.r_cut + model.skin,
            model.new_pair_labile(st.key, params, st.positions.dtype)))(st)
        assert int(e) == 0
        want = st.replace(bonds=bonds, neighbours=neighbours, refreshed_at=st.positions)
        assert not _leaves_equal(want.bonds, st.bonds), k  # the refresh changed the table
        assert _leaves_equal(got, want), k


def test_no_recompilation_when_parameters_change(small):
    model, params, state = small
    ng.run(model, state, params, 100, observables=OBS)
    before = simulate.trace_count()
    for change in (dict(P=0.9), dict(kT=3e-4), dict(kappa=1.1), dict(stress=0.03),
                   dict(speed=1e-3), dict(kappa_inter=0.2, mobility=0.9, dt=0.005)):
        ng.run(model, state, params.replace(**change), 100, observables=OBS)
    assert simulate.trace_count() == before


@pytest.mark.parametrize(
    "change,match",
    [
        (dict(P=1.5), "parameter P"),
        (dict(P=-0.1), "parameter P"),
        (dict(dt=0.0), "parameter dt"),
        (dict(dt=-1e-3), "parameter dt"),
        (dict(kappa=-1.0), "parameter kappa "),
        (dict(kappa_inter=-0.1), "parameter kappa_inter"),
        (dict(kT=0.0), "parameter kT"),
        (dict(stress=-1.0), "parameter stress"),
    ],
)
def test_bad_parameters_raise_before_compiling(small, change, match):
    model, params, state = small
    before = simulate.trace_count()
    with pytest.raises(ValueError, match=match):
        ng.run(model, state, params.replace(**change), 100)
    assert simulate.trace_count() == before


def test_bad_shapes_and_arguments(small):
    model, params, state = small
    wrong = state.replace(positions=state.positions[:-1])
    with pytest.raises(ValueError, match="state.positions must have shape"):
        ng.run(model, wrong, params, 10)
    with pytest.raises(ValueError, match="multiple of record_every"):
        ng.run(model, state, params, 10, record_every=3)
    with pytest.raises(ValueError, match="n_steps must be >= 1"):
        ng.run(model, state, params, 0)
    with pytest.raises(TypeError, match="unknown parameter"):
        params.replace(temperature=1.0)
    with pytest.raises(ValueError, match="unknown observable"):
        ng.run(model, state, params, 10, observables=("stres",))
    with pytest.raises(TypeError, match="parameter P must be a scalar"):
        ng.validate(params.replace(P=np.ones((2, 2))))


def test_stack_states_refuses_what_cannot_be_one_batch(x64):
    """Different samples, precisions or an already batched state: one ValueError naming
    the field and the realisation, before anything is traced."""
    before = simulate.trace_count()
    a, b = ng.make_model(2, 3), ng.make_model(2, 4)
    s0 = ng.init_state(a, 0, jnp.float32)
    with pytest.raises(ValueError, match=r"field .positions of state 1 is float32\[8, 7, 2\], "
                                         r"of state 0 float32\[6"):
        ng.stack_states([s0, ng.init_state(b, 1, jnp.float32)])
    with pytest.raises(ValueError, match="of state 1 is float64.*one precision"):
        ng.stack_states([s0, ng.init_state(a, 1, jnp.float64)])
    with pytest.raises(ValueError, match="state 2 .* each state unbatched"):
        ng.stack_states([s0, s0, ng.stack_states([s0, s0])])
    pair = ng.stack_states([s0, s0])
    with pytest.raises(ValueError, match=r"state 0 is already a batch \(its step has shape "
                                         r"\(2,\)\)"):
        ng.stack_states([pair, pair])
    with pytest.raises(ValueError, match="empty list"):
        ng.stack_states([])
    with pytest.raises(ValueError, match="not a NetworkState"):
        ng.stack_states([s0, {"positions": s0.positions}])
    assert simulate.trace_count() == before
    assert ng.stack_states([s0, ng.init_state(a, 1, jnp.float32)]).positions.shape[0] == 2


def test_batched_parameters_are_validated_per_member_before_compiling():
    """A batched run checks every member of a vector parameter, naming it; a vector in
    an unbatched run, or one of the wrong length, is a TypeError. Nothing is traced."""
    model = ng.make_model(2, 3, loading="stress")
    batch = ng.stack_states([ng.init_state(model, s) for s in (0, 1)])
    before = simulate.trace_count()
    for field, values, member in (("P", [0.8, 1.5], "P[1] = 1.5"),
                                  ("dt", [-0.01, 0.01], "dt[0] = -0.01"),
                                  ("kT", [2.8e-4, np.nan], "kT[1] = nan")):
        with pytest.raises(ValueError, match=re.escape(f"parameter {member} is outside")):
            ng.run(model, batch, ng.Params(**{field: np.asarray(values)}), 10)
    with pytest.raises(TypeError, match="parameter P must be a scalar or a vector of 2 "
                                        r"members, got shape \(3,\)"):
        ng.run(model, batch, ng.Params(P=np.full(3, 0.8)), 10)
    with pytest.raises(TypeError, match=r"parameter P must be a scalar, got shape \(2,\)"):
        ng.run(model, ng.init_state(model, 0), ng.Params(P=np.full(2, 0.8)), 10)
    assert simulate.trace_count() == before
    ng.run(model, batch, ng.Params(P=np.asarray([0.8, 1.0])), 10)  # in range: runs


def test_nonfinite_run_stops_and_reports_step():
    model = ng.make_model(2, 3, kinetics=False)
    state = ng.init_state(model, 0)
    state = state.replace(positions=state.positions.at[0, 1, 0].add(0.9))  # squeeze a spring
    with pytest.raises(ng.NonFiniteError, match=r"node positions became non-finite at step \d+"):
        ng.run(model, state, ng.Params(dt=3.0), 200)


def test_record_and_replay_events(small):
    model, params, state = small
    a, ta = ng.run(model, state, params, 400, record_every=100, observables=OBS,
                   record_events=True)
    assert ta.events.shape == (400, state.bonds.capacity)
    b, tb = ng.run(model, state, params, 400, record_every=100, observables=OBS,
                   replay_events=ta.events)
    np.testing.assert_array_equal(np.asarray(a.positions), np.asarray(b.positions))
    np.testing.assert_array_equal(ta.records["n_total"], tb.records["n_total"])
    # replay ignores the kinetics: with another kT the recorded events still drive the run
    c, _ = ng.run(model, state, params.replace(kT=1e-4), 400, replay_events=ta.events)
    np.testing.assert_array_equal(np.asarray(a.bonds.weight), np.asarray(c.bonds.weight))


def test_overflow_grows_capacity_and_continues():
    """A slot table with no spare room overflows when new candidates appear; the driver
    grows it on the host and the run completes with the same physics."""
    base = ng.make_model(2, 4, loading="stress")
    params = ng.Params(stress=0.05, P=0.0)
    tight = base.replace(slot_capacity=len(base.topology.candidate_pairs(base.r_keep)) + 1,
                         incident_capacity=5)
    big, _ = ng.run(base, ng.init_state(base, 0), params, 300)
    small_state = ng.init_state(tight, 0)
    with pytest.warns(simulate.CapacityWarning, match=r"realisation\(s\) \[0\] at step"):
        grown, _ = ng.run(tight, small_state, params, 300)
    assert grown.bonds.capacity > small_state.bonds.capacity
    assert int(grown.error) == 0
    np.testing.assert_allclose(np.asarray(grown.positions), np.asarray(big.positions),
                               atol=1e-4)


def test_a_capacity_that_keeps_overflowing_stops_naming_the_cause():
    """Allowed no growth, the tight table of the test above stops with a CapacityError
    naming the overflow, the capacities and the likely causes (not a bare RuntimeError)."""
    base = ng.make_model(2, 4, loading="stress")
    tight = base.replace(slot_capacity=len(base.topology.candidate_pairs(base.r_keep)) + 1,
                         incident_capacity=5)
    with pytest.raises(ng.CapacityError, match=r"realisation\(s\) \[0\] at step\(s\) \[\d+\], "
                       r"still after 0 growths .* r_cut \+ skin = 2.2 .* max_grow"):
        ng.run(tight, ng.init_state(tight, 0), ng.Params(stress=0.05, P=0.0), 300, max_grow=0)


def test_a_diverging_dt_stops_at_its_first_overflow_naming_the_stability_limit():
    """RK4 at dt = 0.25, beyond its limit 2.785 / 12.81 = 0.217: the exploding sample
    overflows its incident lists within a few steps; the run stops there, without
    growing anything, and says that dt is the cause."""
    import warnings

    model = ng.make_model(3, 5, loading="velocity")
    with warnings.catch_warnings():
        warnings.simplefilter("error", simulate.CapacityWarning)  # no growth is tried
        with pytest.raises(ng.CapacityError, match=r"at step\(s\) \[\d+\]: dt = 0.25 is beyond "
                           r"the stability limit of the rk4 integrator, 0.2174 .* reduce dt"):
            ng.run(model, ng.init_state(model, 0), ng.Params(dt=0.25, speed=1e-3), 2000,
                   record_every=100)


def test_grow_neighbour_list():
    model = ng.make_model(4, 5)
    state = ng.init_state(model, 0)
    grown = capacity.grow(model, state, NEIGHBOUR_OVERFLOW | SLOT_OVERFLOW)
    assert grown.neighbours.idx.shape[-1] > state.neighbours.idx.shape[-1]
    assert grown.bonds.capacity > state.bonds.capacity
    out, _ = ng.run(model, grown, ng.Params(), 100)
    assert int(out.error) == 0


def _missing_pairs_along_a_pull(refresh_every):
    """Pairs closer than r_c that are not slots of the table, after each of 5 x 2000 steps
    of a 3x5 pull at V = 0.02 d/tau (strain ~0.3). The intra springs count toward the
    valence (2 inter-unit bonds per node): that sparser network tears, and its units
    slide and meet new neighbours, which the denser default network does not do here."""
    import numpy as np

    import nanogel_jax as ng

    model = ng.make_model(3, 5, loading="velocity", refresh_every=refresh_every,
                          intra_counts=True)
    params = ng.Params(P=0.8, speed=0.02)
    state = ng.prepare(model, ng.init_state(model, 0), params, notch=False)
    missing = []
    for _ in range(5):
        state, _ = ng.run(model, state, params, 2000)
        pos = np.asarray(state.positions)[:, 1:, :].reshape(-1, 2)
        near = {tuple(p) for p in model.topology.candidate_pairs(float(params.r_cut), pos)}
        b = state.bonds
        occ = np.asarray(b.occupied)
        table = {tuple(sorted(p)) for p in zip(np.asarray(b.i)[occ].tolist(),
                                               np.asarray(b.j)[occ].tolist(), strict=True)}
        missing.append(len(near - table))
    return missing


def test_displacement_triggered_refresh_keeps_every_pair_within_r_cut_in_the_table():
    """The Verlet criterion: every perimeter pair of different units closer than r_c is a
    slot of the table (so a bond can form on it), although the table is refreshed only
    when a node has moved more than skin/2 since the last refresh. Control: with the
    trigger never checked, pairs that came into range are missing."""
    assert _missing_pairs_along_a_pull(1) == [0] * 5
    assert sum(_missing_pairs_along_a_pull(10**6)) > 0


def test_a_refresh_on_a_unit_list_that_skipped_its_rebuild_inserts_what_a_rebuilt_one_does():
    """The unit neighbour list keeps its last build until a unit centre has moved more
    than candidates.UNIT_SKIN/2, and a candidate refresh on such a list leaves the
    table exactly as one on a list rebuilt at the current positions. The perimeter
    nodes moved by up to 0.2 (beyond skin/2 = 0.1: pairs come into and leave
    r_c + skin), the centres by less than 0.05. Control: centres moved by 0.6 rebuild
    the list."""
    from nanogel_jax import candidates

    model, params = ng.make_model(3, 5), ng.Params()
    st = ng.init_state(model, 2)
    rng = np.random.default_rng(0)
    shift = rng.uniform(-0.2, 0.2, st.positions.shape)
    shift[:, 0, :] = rng.uniform(-0.05, 0.05, shift[:, 0, :].shape)
    pos = st.positions + jnp.asarray(shift, st.positions.dtype)
    refresh = jax.jit(lambda nb, x: candidates.refresh(
        st.bonds, nb, x, st.notch, params.r_cut + model.skin,
        model.new_pair_labile(st.key, params, x.dtype)))
    kept, kept_list, err = refresh(st.neighbours, pos)
    assert int(err) == 0
    np.testing.assert_array_equal(kept_list.reference_position,
                                  st.neighbours.reference_position)  # not rebuilt
    rebuilt_list = candidates.allocate_unit_neighbours(model.neighbor_fn, pos[:, 0, :])
    rebuilt, _, err = refresh(rebuilt_list, pos)
    assert int(err) == 0
    assert not _leaves_equal(kept, st.bonds)  # the refresh changed the table
    assert _leaves_equal(kept, rebuilt)
    _, moved_list, _ = refresh(st.neighbours, pos.at[0, 0, 0].add(0.6))
    assert not np.array_equal(np.asarray(moved_list.reference_position),
                              np.asarray(st.neighbours.reference_position))


@pytest.mark.parametrize("shape,fraction,size", [
    ((1080, 36), 0.04, 2816), ((1080, 36), 0.2, 2816), ((180, 12), 0.3, 1080),
    ((7, 64), 0.5, 500), ((5, 33), 0.0, 10), ((3, 1), 1.0, 2)])
def test_first_true_is_a_sized_nonzero(shape, fraction, size):
    """candidates.first_true, the compaction of a refresh, gives what jnp.nonzero with
    a size gives (first entries in order, 0 beyond the last), with the count: sparse and
    dense masks, more true entries than the size, none, rows of 1 to 64 entries."""
    from nanogel_jax import candidates

    mask = jnp.asarray(np.random.default_rng(size).uniform(size=shape) < fraction)
    index, count = jax.jit(candidates.first_true, static_argnums=1)(mask, size)
    np.testing.assert_array_equal(index, jnp.nonzero(mask.ravel(), size=size,
                                                     fill_value=0)[0])
    assert int(count) == int(mask.sum())


def test_a_traced_cut_off_beyond_the_listed_pairs_warns():
    """Params.r_cut beyond the model's listed pairs (its r_cut + skin): pairs in between
    never form, and the run says so; one cut-off, or no formation, is quiet."""
    import warnings

    from nanogel_jax.errors import CutOffWarning

    model = ng.make_model(2, 3, r_cut=1.5)  # lists pairs to 1.5 + 0.2
    state = ng.init_state(model, 0)
    with pytest.warns(CutOffWarning, match="r_cut = 2 reaches beyond .* = 1.7"):
        ng.run(model, state, ng.Params(r_cut=2.0), 5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CutOffWarning)
        ng.run(model, state, ng.Params(r_cut=1.5), 5)
        ng.run(model.replace(reform=False), state, ng.Params(r_cut=2.0), 5)


@pytest.mark.slow
def test_a_state_fitted_to_larger_capacities_runs_the_same_numbers(small):
    """Padding a state to the capacities of a grown one (more slots, incident entries
    and unit neighbours; how a refilled batch takes a newcomer) changes no number."""
    model, params, state = small
    grown = capacity.grow(model, state, SLOT_OVERFLOW | NEIGHBOUR_OVERFLOW)
    fitted = capacity.fit_capacities(model, state, capacity.capacities(grown))
    assert capacity.capacities(fitted) == capacity.capacities(grown)
    assert capacity.capacities(fitted) != capacity.capacities(state)
    a, ta = ng.run(model, state, params, 300, record_every=100, observables=OBS)
    b, tb = ng.run(model, fitted, params, 300, record_every=100, observables=OBS)
    np.testing.assert_array_equal(np.asarray(a.positions), np.asarray(b.positions))
    for k in OBS:
        np.testing.assert_array_equal(ta.records[k], tb.records[k])


def test_without_throw_a_member_that_goes_non_finite_freezes_and_the_others_run_on():
    """``throw=False``: the failing member keeps its last good state and says what and
    when (error bits, error_step, a warning); its batchmate runs as it would alone."""
    model = ng.make_model(2, 3, kinetics=False)
    s = ng.init_state(model, 0)
    s = s.replace(positions=s.positions.at[0, 1, 0].add(0.9))  # squeeze a spring
    batch = ng.stack_states([s, s])
    params = ng.Params(dt=np.asarray([0.01, 3.0]))
    with pytest.raises(ng.NonFiniteError, match="in realisation 1 of the batch"):
        ng.run(model, batch, params, 200, record_every=50)
    with pytest.warns(ng.NonFiniteWarning, match=r"non-finite at step \d+ in realisation 1 "
                                                 "of the batch.*froze"):
        out, traj = ng.run(model, batch, params, 200, record_every=50,
                           observables=("energy",), throw=False)
    error, at = np.asarray(out.error), np.asarray(out.error_step)
    assert error[0] == 0 and at[0] == -1
    assert error[1] & NONFINITE_POSITIONS and 0 <= at[1] < 200
    assert int(out.step[0]) == 200 and int(out.step[1]) == at[1]  # frozen before the failure
    assert np.all(np.isfinite(np.asarray(out.positions)))  # nothing non-finite returned
    alone, t_alone = ng.run(model, s, ng.Params(dt=0.01), 200, record_every=50,
                            observables=("energy",))
    np.testing.assert_allclose(np.asarray(out.positions[0]), np.asarray(alone.positions),
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(traj.records["energy"][0], t_alone.records["energy"],
                               rtol=1e-6)
