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
    """A state file of format 2 (no position residual) loads with a zero residual and
    every other leaf as written."""
    import json

    model = ng.make_model(3, 4)
    state, _ = ng.run(model, ng.init_state(model, 0), ng.Params(), 30)
    assert np.any(np.asarray(state.position_residual) != 0)  # float32 sums dropped bits
    arrays = checkpoint.state_arrays(model, state.replace(position_residual=None))
    header = json.loads(str(arrays["header"]))
    header["format"] = 2
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "old.npz", **arrays)
    loaded = checkpoint.load_state(tmp_path / "old.npz", model)
    _leaves_equal(loaded, state.replace(position_residual=np.zeros_like(state.positions)))
