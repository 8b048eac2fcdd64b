import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import nanogel_jax as ng
from nanogel_jax import potentials


def test_pair_potential_minimum_at_delta():
    res = minimize_scalar(lambda r: float(potentials.lsm_energy(r, 1.0)), bounds=(0.5, 2.0),
                          method="bounded", options={"xatol": 1e-10})
    assert abs(res.x - 1.0) < 1e-6
    assert abs(float(potentials.lsm_force(1.0, 1.0))) < 1e-15
    # F < 0 (tension) when stretched, > 0 when compressed
    assert potentials.lsm_force(1.2, 1.0) < 0 < potentials.lsm_force(0.8, 1.0)


def _perturbed_state(model, seed, scale, x64=True):
    state = ng.init_state(model, seed=0, dtype=jnp.float64 if x64 else None)
    rng = np.random.default_rng(seed)
    pos = np.asarray(state.positions) + scale * rng.standard_normal(state.positions.shape)
    b = state.bonds
    # a mix of connected, broken (repelling) and candidate slots
    occ = np.asarray(b.occupied)
    w = np.asarray(b.weight).copy()
    bonded = np.asarray(b.bonded).copy()
    flip = occ & (rng.random(occ.shape) < 0.3) & bonded
    w[flip] = 0.0
    bonds = b.replace(weight=jnp.asarray(w), bonded=jnp.asarray(bonded))
    return state.replace(positions=jnp.asarray(pos), bonds=bonds)


@pytest.mark.parametrize("excluded_volume", [False, True])
def test_forces_match_finite_differences_of_energy(x64, excluded_volume):
    model = ng.make_model(5, 10, loading="stress", excluded_volume=excluded_volume)
    params = ng.Params(stress=0.3)
    # a perturbation in which no force-bearing pair lies within 1e-3 of the cut-off
    for seed in range(1, 50):
        state = _perturbed_state(model, seed=seed, scale=0.05)
        b = state.bonds
        _, r = potentials.slot_vectors(state.positions, b)
        bearing = np.asarray(b.occupied) & (np.asarray(b.bonded) | excluded_volume)
        if np.all(np.abs(np.asarray(r)[bearing] - params.r_cut) > 1e-3):
            break
    else:
        pytest.fail("no perturbation keeps pairs away from r_cut")

    force = np.asarray(model.vector_field(0.0, state.positions, (b, params)) / params.mobility)
    energy = jax.jit(lambda x: model.energy(x, b, params))
    x0 = np.asarray(state.positions)
    rng = np.random.default_rng(0)
    # every edge node's x (where the stress pulls), and 120 coordinates at random
    t = model.topology
    edge = np.flatnonzero((t.left_edge | t.right_edge).reshape(-1)) * 2
    flat = np.union1d(edge, rng.choice(x0.size, size=120, replace=False))
    h = 1e-6
    fd = []
    for k in flat:
        e = np.zeros(x0.size)
        e[k] = h
        e = e.reshape(x0.shape)
        fd.append(-(float(energy(x0 + e)) - float(energy(x0 - e))) / (2 * h))
    fd = np.array(fd)
    got = force.reshape(-1)[flat]
    scale = np.max(np.abs(fd))
    np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-6 * scale)
    # and against -grad of the same energy, everywhere
    g = -np.asarray(jax.grad(lambda x: model.energy(x, b, params))(state.positions))
    np.testing.assert_allclose(force, g, rtol=1e-9, atol=1e-12)


def test_empty_slots_give_finite_gradients(x64):
    """Empty slots hold the pair (0, 0) at r = 0: no NaN may leak into gradients."""
    model = ng.make_model(2, 3)
    state = ng.init_state(model, 0, dtype=jnp.float64)
    assert not bool(np.all(np.asarray(state.bonds.occupied)))  # there are empty slots
    params = ng.Params()

    def loss(x, kappa_inter):
        p = params.replace(kappa_inter=kappa_inter)
        return jnp.sum(potentials.network_forces(x, state.bonds, p) ** 2) + model.energy(
            x, state.bonds, p)

    gx, gk = jax.grad(loss, argnums=(0, 1))(state.positions, 1.0 / 6.0)
    assert np.all(np.isfinite(np.asarray(gx))) and np.isfinite(float(gk))


def test_float32_forces_close_to_float64(x64):
    model = ng.make_model(3, 4)
    params = ng.Params()
    s64 = _perturbed_state(model, seed=2, scale=0.05)
    f64 = np.asarray(potentials.network_forces(s64.positions, s64.bonds, params))
    s32 = jax.tree_util.tree_map(
        lambda a: a.astype(jnp.float32) if a.dtype == jnp.float64 else a, s64)
    f32 = np.asarray(potentials.network_forces(s32.positions, s32.bonds,
                                               params.astype(jnp.float32)))
    assert f32.dtype == np.float32
    np.testing.assert_allclose(f32, f64, atol=2e-5 * np.abs(f64).max())


def test_batched_take_matches_indexing_and_its_gradient_is_the_scatter_add(x64):
    """``take`` under ``vmap`` (its own batching rule: one flat gather) gives what row-wise
    indexing gives, for every combination of batched arguments and nested vmaps, and
    its reverse-mode gradient is the scatter-add of the cotangent (checked with
    ``np.add.at``, an independent computation)."""
    rng = np.random.default_rng(0)
    values = jnp.asarray(rng.normal(size=(3, 5, 7)))
    index = jnp.asarray(rng.integers(0, 7, size=(3, 5, 4)), jnp.int32)  # repeats included
    v, i = np.asarray(values), np.asarray(index)
    both = jax.vmap(jax.vmap(potentials.take))(values, index)
    np.testing.assert_array_equal(both, np.take_along_axis(v, i, axis=-1))
    only_values = jax.vmap(potentials.take, in_axes=(0, None))(values[:, 0], index[0, 0])
    np.testing.assert_array_equal(only_values, v[:, 0][:, i[0, 0]])
    only_index = jax.vmap(potentials.take, in_axes=(None, 0))(values[0, 0], index[:, 0])
    np.testing.assert_array_equal(only_index, v[0, 0][i[:, 0]])

    weights = jnp.asarray(rng.normal(size=index.shape))

    def loss(x):
        return jnp.sum(weights * jax.vmap(jax.vmap(potentials.take))(x, index))

    expected = np.zeros_like(v)
    for a in range(3):
        for b in range(5):
            np.add.at(expected[a, b], i[a, b], np.asarray(weights)[a, b])
    np.testing.assert_allclose(jax.grad(loss)(values), expected, rtol=0, atol=1e-14)
    np.testing.assert_allclose(jax.jacfwd(loss)(values), expected, rtol=0, atol=1e-14)
