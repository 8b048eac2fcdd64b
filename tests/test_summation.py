"""Compensated summation of the position updates (``integrators/summation.py``): float32
sums of increments below the spacing of the coordinates keep what plain sums drop, and a
slow float32 pull follows the float64 one."""

import jax
import jax.numpy as jnp
import numpy as np

import nanogel_jax as ng
from nanogel_jax.integrators import summation


def test_two_sum_carries_the_exact_rounding_error():
    """:math:`y_{n+1} + r_{n+1} = y_n + \\Delta y + r_n` exactly (checked in float64,
    where the sum of two float32 numbers of these magnitudes is exact), for coordinates
    and increments spanning twenty binades."""
    rng = np.random.default_rng(3)
    y = (rng.uniform(-30, 30, 4000)).astype(np.float32)
    dy = (rng.standard_normal(4000) * 10.0 ** rng.uniform(-9, 0, 4000)).astype(np.float32)
    r = (rng.standard_normal(4000) * 1e-7).astype(np.float32)
    s, e = jax.jit(summation.compensated_advance)(jnp.asarray(y), jnp.asarray(r),
                                                  jnp.asarray(dy))
    exact = y.astype(np.float64) + (dy.astype(np.float64) + r.astype(np.float64))
    d = (dy + r).astype(np.float64)  # the increment as float32 adds it
    np.testing.assert_array_equal(np.asarray(s, np.float64) + np.asarray(e, np.float64),
                                  y.astype(np.float64) + d)
    assert np.max(np.abs(np.asarray(s, np.float64) - exact)) <= np.max(np.spacing(
        np.abs(np.asarray(s))))


def test_increments_below_the_spacing_add_up():
    """Twenty thousand increments of 0 .. 6e-7 onto float32 coordinates near 10 (spacing
    9.5e-7): a plain sum drops most of them, the compensated sum stays within one
    spacing of the float64 sum."""
    rng = np.random.default_rng(11)
    y0 = np.array([10.0, 9.3, -11.7, 12.1], np.float32)
    incs = rng.uniform(0.0, 6e-7, (20_000, 4)).astype(np.float32)
    exact = y0.astype(np.float64) + incs.astype(np.float64).sum(0)

    def body(carry, inc):
        y, r = summation.compensated_advance(*carry, inc)
        return (y, r), None

    (y, r), _ = jax.lax.scan(body, (jnp.asarray(y0), jnp.zeros(4, jnp.float32)),
                             jnp.asarray(incs))
    plain = y0.copy()
    for inc in incs:
        plain = plain + inc
    spacing = np.spacing(np.abs(exact).astype(np.float32)).astype(np.float64)
    compensated_error = np.abs(np.asarray(y, np.float64) - exact)
    plain_error = np.abs(plain.astype(np.float64) - exact)
    assert np.all(compensated_error <= spacing), compensated_error / spacing
    assert np.all(plain_error > 1000 * spacing), plain_error / spacing  # the failure mode


def test_a_slow_float32_pull_follows_the_float64_pull():
    """A 3x4 sample pulled at 2e-5 d/tau (kinetics off, RK4, dt = 0.01) moves its
    clamped edges 2e-7 per step, a fifth of the float32 spacing at the sample's largest
    coordinate. Over 6000 steps the nodes move thousands of spacings, and every float32
    node's displacement stays within two spacings of the float64 run's (measured: 0.34
    at most; with plain float32 sums, 150)."""
    model = ng.make_model(3, 4, kinetics=False, loading="velocity")
    params = ng.Params(speed=2e-5)
    ends = {}
    for dtype in (jnp.float32, jnp.float64):
        with jax.enable_x64(dtype == jnp.float64):
            state = ng.init_state(model, 0, dtype=dtype)
            state, _ = ng.run(model, state, params, 1000)  # relax the lattice first
            start = np.asarray(state.positions, np.float64)
            state, _ = ng.run(model, state, params, 6000)
            residual = np.asarray(state.position_residual, np.float64)
            ends[dtype] = (start, np.asarray(state.positions, np.float64) + residual)
    assert np.all(residual == 0)  # float64 updates are not compensated
    (start32, end32), (start64, end64) = ends[jnp.float32], ends[jnp.float64]
    spacing = float(np.spacing(np.float32(np.abs(end64).max())))
    moved = np.abs(end64 - start64) / spacing
    assert np.median(moved) > 1000  # the nodes moved far, in steps below the spacing
    assert np.max(np.abs((end32 - start32) - (end64 - start64))) / spacing < 2
