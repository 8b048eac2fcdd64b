"""Constant-stress scene: no fracture without load; a cut sample is fractured at once."""

import jax
import jax.numpy as jnp
import numpy as np

import nanogel_jax as ng
from nanogel_jax.analysis.fracture import fractured
from nanogel_jax.lattice import N_PERIM
from nanogel_jax.scenes.creep import Creep, run_creep


def _cut_column(model, state, column):
    """Empty every slot joining a unit of column <= ``column`` to one of column > ``column``."""
    col = jnp.asarray(model.topology.unit_col)
    b = state.bonds
    ci, cj = col[b.i // N_PERIM], col[b.j // N_PERIM]
    across = (jnp.minimum(ci, cj) <= column) & (jnp.maximum(ci, cj) > column)
    return state.replace(bonds=b.replace(weight=jnp.where(across, 0.0, b.weight),
                                         bonded=b.bonded & ~across))


def _batch(model, params, seeds):
    st = ng.stack_states([ng.init_state(model, s) for s in seeds])
    return ng.prepare(model.replace(loading="free"), st, params, n_equilibrate=100, notch=False)


def test_zero_load_never_fractures():
    model = ng.make_model(2, 3, loading="stress")
    params = ng.Params(P=0.5, stress=0.0)
    out = run_creep(model, _batch(model, params, [0, 1]), params,
                    Creep(horizon=2000, check_every=250))
    assert not out["broken"].any()
    assert np.all(out["fracture_step"] == -1) and np.all(np.isnan(out["fracture_time"]))


def test_cut_sample_fractures_at_first_check():
    # reform off: cut bonds at r ~ 1 would otherwise reform within a step or two
    model = ng.make_model(2, 4, loading="stress", reform=False)
    params = ng.Params(P=0.5, stress=0.005)
    state = _batch(model, params, [3, 4])
    intact = [bool(fractured(model, jax.tree_util.tree_map(lambda x, b=b: x[b], state), params))
              for b in range(2)]
    assert not any(intact)
    cut = _cut_column(model, state, column=1)
    config = Creep(horizon=1000, check_every=100)
    from test_scenes_stretch import _Bar

    bar = _Bar()
    out = run_creep(model, cut, params, config, progress=bar)
    assert bar.n == config.horizon  # stopped early, the bar still ends full
    assert out["broken"].all()
    np.testing.assert_array_equal(out["fracture_step"], [config.check_every] * 2)
    np.testing.assert_allclose(out["fracture_time"], config.check_every * params.dt)
    held = run_creep(model, state, params, config)  # the uncut control holds
    assert not held["broken"].any()


def test_a_sweep_through_one_refilled_batch_gives_the_numbers_of_a_batch_per_point():
    """Every (stress, seed) of a sweep through one batch of 3 rows, a fractured member's
    row taken by the next, breaks at the step it breaks at when its point runs as one
    batch: bit for bit, although members enter the batch at different chunks and beside
    other stresses."""
    from nanogel_jax.scenes.creep import creep_sweep
    from nanogel_jax.scenes.samples import network_digests

    model = ng.make_model(2, 3, loading="stress")
    params = ng.Params(P=0.5)
    config = Creep(horizon=1500, check_every=100, chunk_checks=3)
    stresses, seeds = [0.02, 0.2, 0.4], [5, 6]
    expected = []
    for sigma in stresses:
        p = params.replace(stress=sigma)
        expected.append(run_creep(model, _batch(model, p, seeds), p, config)["fracture_step"])
    values = {"stress": np.repeat(stresses, len(seeds))}
    member_seeds = np.tile(seeds, len(stresses))
    out = creep_sweep(model, params, values,
                      lambda rows, p: _batch(model, p, member_seeds[rows].tolist()),
                      network_digests, config, batch_size=3)
    steps = np.asarray(expected).ravel()
    assert len(set(steps.tolist())) >= 3  # members finish at different chunks: refills
    np.testing.assert_array_equal(out["fracture_step"], steps)
