"""State files: a prepared batch saved and loaded back bit for bit; files that do not fit
are refused with the difference named."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import checkpoint


def _leaves_equal(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        assert np.asarray(x).dtype == np.asarray(y).dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_prepared_batch_round_trip_and_runs_on_identically(tmp_path):
    model = ng.make_model(3, 4)
    params = ng.Params(P=0.7)
    state = ng.prepare(model, ng.stack_states([ng.init_state(model, s) for s in (0, 1)]),
                       params, n_equilibrate=20)
    path = checkpoint.save_state(tmp_path / "prepared.npz", model, state)
    back = checkpoint.load_state(path, model)
    _leaves_equal(state, back)
    a, _ = ng.run(model, state, params, 50)
    b, _ = ng.run(model, back, params, 50)
    _leaves_equal(a, b)


def test_files_that_do_not_fit_are_refused(tmp_path):
    model = ng.make_model(3, 4)
    path = checkpoint.save_state(tmp_path / "s.npz", model, ng.init_state(model, 0))
    with pytest.raises(ValueError, match="3x4 sample, the model is 3x5"):
        checkpoint.load_state(path, ng.make_model(3, 5))
    with pytest.raises(ValueError, match="float32 state, float64 was asked"):
        checkpoint.load_state(path, model, dtype=jnp.float64)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a nanogel_jax state file"):
        checkpoint.load_state(tmp_path / "junk.npz", model)
    with pytest.raises(TypeError, match="NetworkState"):
        checkpoint.save_state(tmp_path / "x.npz", model, {"positions": 1})


def test_a_state_file_written_without_the_position_residual_is_read_with_it(tmp_path):
    """A state file of format 2 (no position residual, no nodes of the force list) loads
    with a zero residual, the nodes of its force list and every other leaf as written."""
    model = ng.make_model(3, 4)
    state, _ = ng.run(model, ng.init_state(model, 0), ng.Params(), 30)
    assert np.any(np.asarray(state.position_residual) != 0)  # float32 sums dropped bits
    _write_old(tmp_path / "old.npz", model, 2, state.replace(
        position_residual=None, bonds=state.bonds.replace(force_i=None, force_j=None)))
    loaded = checkpoint.load_state(tmp_path / "old.npz", model)
    _leaves_equal(loaded, state.replace(position_residual=np.zeros_like(state.positions)))


@pytest.mark.parametrize("batch", [None, 2])
def test_a_state_file_written_without_the_nodes_of_the_force_list_is_read_with_them(
        tmp_path, batch):
    """A state file of format 3 (the force list without its slots' nodes), of one
    realisation or a batch, loads bit for bit as the state it was written from."""
    model = ng.make_model(3, 4, loading="stress")
    params = ng.Params(stress=0.1, P=0.0)
    if batch is None:
        state = ng.init_state(model, 0)
    else:
        state = ng.stack_states([ng.init_state(model, s) for s in range(batch)])
    state, _ = ng.run(model, state, params, 300)  # refreshes and formations
    assert np.any(np.asarray(state.bonds.force_slot) < state.bonds.capacity)
    _write_old(tmp_path / "old.npz", model, 3, state.replace(
        bonds=state.bonds.replace(force_i=None, force_j=None)))
    _leaves_equal(checkpoint.load_state(tmp_path / "old.npz", model), state)


def _write_old(path, model, format_version, state):
    """``state`` (with the leaves of an older format) written as a file of that format."""
    import json

    arrays = checkpoint.state_arrays(model, state)
    header = json.loads(str(arrays["header"]))
    header["format"] = format_version
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
