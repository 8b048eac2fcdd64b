"""The sizes a batch shrinks to and the rows it keeps (nanogel_jax/sweep.py); the runs
through it are tested in test_scenes_stretch.py and test_ensemble.py."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanogel_jax.sweep import compact, compaction_sizes, member_params, repeat_after


@settings(max_examples=200, deadline=None)
@given(batch=st.integers(1, 300), n_dev=st.integers(1, 8))
def test_sizes_halve_down_to_the_devices_in_multiples_of_them(batch, n_dev):
    sizes = compaction_sizes(batch, n_dev)
    assert sizes[0] >= batch and sizes[0] - batch < n_dev
    assert all(s % n_dev == 0 for s in sizes)
    assert np.all(np.diff(sizes) < 0)
    assert sizes[-1] == n_dev
    assert len(sizes) - 1 <= int(np.ceil(np.log2(batch)))  # at most log2 B more programs


@settings(max_examples=200, deadline=None)
@given(data=st.data(), batch=st.integers(1, 64), n_dev=st.integers(1, 4))
def test_compaction_keeps_every_running_row_in_the_smallest_size(data, batch, n_dev):
    sizes = compaction_sizes(batch, n_dev)
    rows = np.arange(sizes[0])
    rows[batch:] = -1
    running = data.draw(st.lists(st.integers(0, batch - 1), min_size=1, unique=True))
    live = np.sort(np.asarray(running))
    out = compact(rows, live, sizes, pad=int(live[0]))
    fits = [s for s in sizes if s >= live.size]
    if min(fits) >= len(rows):
        assert out is None
        return
    keep, kept = out
    assert len(keep) == min(fits)
    np.testing.assert_array_equal(kept[:live.size], rows[live])  # the members, in order
    assert np.all(kept[live.size:] == -1)  # the filling holds no member
    assert np.all(keep[live.size:] == live[0])


def test_member_params_take_only_leaves_with_a_member_axis():
    from nanogel_jax import Params

    p = Params(P=np.array([0.5, 0.6, 0.7]), stress=0.2)
    q = member_params(p, np.array([2, 0]), 3)
    np.testing.assert_array_equal(q.P, [0.7, 0.5])
    assert float(q.stress) == 0.2


def test_records_after_a_members_last_repeat_it():
    records = {"x": np.arange(12.0).reshape(3, 4)}
    repeat_after(records, np.array([1, -1, 3]))
    np.testing.assert_array_equal(records["x"], [[0, 1, 1, 1], [4, 5, 6, 7], [8, 9, 10, 11]])


def test_members_entering_later_record_on_their_own_clock():
    """Four members through a batch of two: the two that enter when the first two have
    finished record their own steps, the numbers of the four run as one batch."""
    import jax

    import nanogel_jax as ng
    from nanogel_jax import simulate, sweep

    model = ng.make_model(3, 4, loading="velocity")
    params = ng.Params(speed=5e-3)
    every = ng.prepare(model, ng.stack_states([ng.init_state(model, s) for s in range(4)]),
                       params, n_equilibrate=10)
    _, whole = simulate.run(model, every, params, 200, record_every=50,
                            observables=("strain", "n_total"))
    waiting = [2, 3]

    def enter(state, rows):
        if np.any(rows < 0) and waiting:
            state = jax.tree_util.tree_map(np.array, state)
            for r in np.flatnonzero(rows < 0):
                m = waiting.pop(0)
                for x, v in zip(jax.tree_util.tree_leaves(state),
                                jax.tree_util.tree_leaves(every), strict=True):
                    x[r] = np.asarray(v)[m]
                rows = np.where(np.arange(len(rows)) == r, m, rows)
        return state, rows, bool(waiting)

    first = jax.tree_util.tree_map(lambda x: np.asarray(x)[:2], every)
    _, records, left, _ = sweep.run(model, first, params, 200, record_every=50,
                                    chunk_steps=100, observables=("strain", "n_total"),
                                    n_members=4, enter=enter)
    np.testing.assert_array_equal(left, [3, 3, 3, 3])  # each ran its own 200 steps
    for k in ("strain", "n_total"):
        np.testing.assert_array_equal(records[k], np.asarray(whole.records[k]))


@pytest.mark.parametrize("n, every, most, want", [
    (200, 50, 20_000, 200),  # a short chunk: one call
    (850, 170, 100, 170),  # records longer than the cap: one record per call
    (400, 50, 150, 100),  # the most whole records that split the chunk evenly
    (350, 50, 150, 50),  # 7 records: no even split under the cap but one by one
])
def test_calls_split_a_chunk_into_equal_whole_records(monkeypatch, n, every, most, want):
    from nanogel_jax import sweep

    monkeypatch.setattr(sweep, "CALL_STEPS", most)
    got = sweep.call_steps(n, every)
    assert got == want and n % got == 0 and got % every == 0


def test_a_chunk_split_into_calls_gives_the_numbers_of_one_call(monkeypatch):
    """Calls of one record each (a stop within a record, not within the chunk) give the
    records and the final state of the chunk in one call, bit for bit."""
    import jax

    import nanogel_jax as ng
    from nanogel_jax import simulate, sweep

    model = ng.make_model(3, 4, loading="velocity")
    params = ng.Params(speed=5e-3)
    batch = ng.prepare(model, ng.stack_states([ng.init_state(model, s) for s in range(2)]),
                       params, n_equilibrate=10)
    calls = []
    run = simulate.run

    def counted(*args, **kwargs):
        calls.append(kwargs["chunk_steps"])
        return run(*args, **kwargs)

    monkeypatch.setattr(simulate, "run", counted)
    out = {}
    for most in (20_000, 50):
        monkeypatch.setattr(sweep, "CALL_STEPS", most)
        out[most] = sweep.run(model, batch, params, 200, record_every=50, chunk_steps=200,
                              observables=("strain", "n_total", "stress"))
    assert calls == [200, 50]
    (one, rec_one, _, _), (split, rec_split, _, _) = out[20_000], out[50]
    for k in rec_one:
        np.testing.assert_array_equal(rec_split[k], rec_one[k])
    for a, b in zip(jax.tree_util.tree_leaves(split), jax.tree_util.tree_leaves(one),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
