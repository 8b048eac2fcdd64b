r"""Random draws keyed by (realisation key, step counter, bond slot).

The uniform of slot ``s`` at step ``n`` is a pure function of ``(key, n, s)``, so
chunked, resumed and batched runs draw the same numbers, and a slot keeps its stream
when the table grows.

``impl="hash"`` (default) is a counter-based generator: the 32-bit integer hash
*triple32* (C. Wellons, hash-prospector; a bijection with near-ideal avalanche) applied
twice to the counter with both key words mixed in. It is one fused elementwise kernel,
about 10x cheaper per step than ``jax.random`` on the CPU (measured in
``benchmarks/NOTES.md``). ``impl="threefry"`` uses ``jax.random.uniform(fold_in(key, n))``
instead; the statistical tests run both.

Uniforms lie in the open interval (0, 1) and are compared as ``u < p``: in float32
they are :math:`(x + 1/2)\,2^{-32}` for 32 random bits x, exact near 0 (so a per-step
probability below :math:`1.2\times 10^{-10}` never fires: lifetimes above about
:math:`10^{10}` steps count as infinite); in float64 two words give :math:`2^{-64}`
resolution near 0. Rounding near 1 is clipped below 1, so p = 1 always fires.

Draws of a coarse step that a fine one shares (:func:`substep_uniform`): a step of
:math:`k\,\Delta t'` takes the draws :math:`u_0..u_{k-1}` of the fine steps
:math:`kn..kn+k-1` it spans and uses

.. math:: v = 1 - (1 - \min_j u_j)^k,

itself uniform on (0, 1) (the minimum of k uniforms has :math:`P(\min \le m) =
1 - (1-m)^k`). An event of per-step probability p fires when :math:`v < p`, that is when
some :math:`u_j < 1 - (1-p)^{1/k}`, the probability that spreads p evenly over the k
fine steps: a coarse and a fine run of the same key then fire the same slots in the
same windows while their probabilities agree (common random numbers), and each is
exact in distribution on its own.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

IMPLS = ("hash", "threefry")
_GOLDEN = 0x9E3779B9


def triple32(x):
    """The triple32 integer hash on uint32 arrays (bijective)."""
    x = x ^ (x >> 17)
    x = x * jnp.uint32(0xED5AD4BB)
    x = x ^ (x >> 11)
    x = x * jnp.uint32(0xAC4C1B51)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x31848BAB)
    return x ^ (x >> 14)


def hash_bits(key, step, n: int, stream: int = 0):
    """``n`` pseudo-random uint32 words for ``(key, step)``; ``stream`` selects a substream."""
    key = jnp.asarray(key, jnp.uint32)
    salt = jnp.uint32((stream * _GOLDEN) & 0xFFFFFFFF)
    s = triple32(jnp.asarray(step).astype(jnp.uint32) ^ key[0] ^ salt)
    x = jnp.arange(n, dtype=jnp.uint32) * jnp.uint32(_GOLDEN) + s
    return triple32(triple32(x) ^ key[1])


def uniform(key, step, n: int, dtype, impl: str = "hash"):
    """``n`` uniforms in (0, 1) of ``dtype`` for slot indices ``0..n-1`` at ``step``."""
    dtype = jnp.dtype(dtype)
    if impl == "threefry":
        tiny = jnp.finfo(dtype).tiny
        return jax.random.uniform(jax.random.fold_in(key, step), (n,), dtype, minval=tiny)
    if impl != "hash":
        raise ValueError(f"rng must be one of {IMPLS}, got {impl!r}")
    scale = 2.0**-32
    hi = hash_bits(key, step, n, 0).astype(dtype)
    if dtype == jnp.float64:
        u = (hi + (hash_bits(key, step, n, 1).astype(dtype) + 0.5) * scale) * scale
    else:
        u = (hi + 0.5) * scale  # exact near 0, where small probabilities are decided
    return jnp.minimum(u, 1.0 - jnp.finfo(dtype).epsneg)  # rounding must not reach 1


def substep_uniform(key, step, n: int, dtype, impl: str = "hash", substeps: int = 1):
    r"""The uniforms of a step spanning the ``substeps`` fine steps
    ``substeps * step .. substeps * step + substeps - 1``: :math:`v = 1 - (1 - \min_j
    u_j)^k`. For :math:`k = 2^j` (the presets' 2 and 4) by :math:`j` doublings
    :math:`v \to v(2 - v)` (:math:`1 - (1 - v)^2`, no cancellation: relative error of
    a few ulp, exact near 0 in float32), three times cheaper than the general
    ``-expm1(k log1p(-min u))`` the other k use. One substep is :func:`uniform`
    itself."""
    if substeps == 1:
        return uniform(key, step, n, dtype, impl)
    first = jnp.asarray(step) * substeps
    m = uniform(key, first, n, dtype, impl)
    for j in range(1, substeps):
        m = jnp.minimum(m, uniform(key, first + j, n, dtype, impl))
    if substeps & (substeps - 1) == 0:
        v = m
        for _ in range(substeps.bit_length() - 1):
            v = v * (2.0 - v)
    else:
        v = -jnp.expm1(substeps * jnp.log1p(-m))
    return jnp.minimum(v, 1.0 - jnp.finfo(jnp.dtype(dtype)).epsneg)


def pair_uniform(key, i, j, n_perimeter: int, stream: int, dtype):
    r"""A uniform in (0, 1) for each node pair ``(i, j)``, a pure function of
    ``(key, stream, i, j)``: the same pair draws the same number whenever, and in
    whichever slot, it is drawn (float32 resolution :math:`2^{-32}` near 0)."""
    key = jnp.asarray(key, jnp.uint32)
    s = triple32(key[0] ^ jnp.uint32((stream * _GOLDEN) & 0xFFFFFFFF))
    pair = (jnp.asarray(i).astype(jnp.uint32) * jnp.uint32(n_perimeter)
            + jnp.asarray(j).astype(jnp.uint32))
    bits = triple32(triple32(pair * jnp.uint32(_GOLDEN) + s) ^ key[1])
    u = (bits.astype(dtype) + 0.5) * 2.0**-32
    return jnp.minimum(u, 1.0 - jnp.finfo(dtype).epsneg)
