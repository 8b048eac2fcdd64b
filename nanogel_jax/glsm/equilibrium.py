r"""Static equilibria of a loaded gLSM body: the long-time and the instantaneous limits.

Solves :math:`B^T\big(f(x, \theta, \varphi) + f^{ext}(x)\big) = 0` for
:math:`x = X + Bq` by Newton's method (least-squares steps, so rigid modes of a free
body do no harm), in float64 on the host. ``memory="relaxed"`` sets the memory at
its fixed point :math:`\theta = \Gamma(x)`, :math:`\varphi = \log J(x)` (the
long-time limit of creep); ``memory="frozen"`` holds :math:`\theta = \Gamma^0`,
:math:`\varphi = \log\lambda_\perp` (the glassy, instantaneous response).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .dynamics import Body, Loading, make_external_force, memory_target
from .energy import DEFAULT_FORM, make_forces
from .geometry import ReferenceGeometry
from .params import GelParams, validate

MEMORY_LIMITS = ("relaxed", "frozen")


@functools.lru_cache(maxsize=32)
def _newton_parts(body: Body, loading: Loading, form: str, memory: str):
    """Jitted residual and Jacobian ``(q, params)`` in float64 (built once per scene)."""
    g = body.geom
    geom = ReferenceGeometry(*(jnp.asarray(np.asarray(a)) for a in
                               (g.elements, g.X_el, g.two_A0, g.gamma0, g.nodal_area)))
    forces = make_forces(form)
    external = make_external_force(loading, body.n_nodes)
    target = memory_target(geom)
    X = np.zeros((body.n_nodes, 2))
    X[np.asarray(g.elements)] = np.asarray(g.X_el, np.float64)
    B = jnp.asarray(body.velocity_basis, jnp.float64)

    def residual(q, p):
        x = jnp.asarray(X) + (B @ q).reshape(X.shape)
        if memory == "relaxed":
            theta, phi = target(x, p)
        else:
            theta, phi = geom.gamma0, jnp.full(geom.two_A0.shape, jnp.log(p.lambda_perp))
        return B.T @ (forces(x, theta, phi, geom, p) + external(x, p)).reshape(-1)

    def load_scale(p):
        return jnp.linalg.norm(B.T @ external(jnp.asarray(X), p).reshape(-1))

    return X, jax.jit(residual), jax.jit(jax.jacfwd(residual)), jax.jit(load_scale)


def static_equilibrium(
    body: Body,
    loading: Loading,
    params: GelParams,
    *,
    form: str = DEFAULT_FORM,
    memory: str = "relaxed",
    tol: float = 1e-10,
    max_iter: int = 60,
) -> np.ndarray:
    """Equilibrium node positions ``(N, 2)`` (float64) of ``body`` under ``loading``.

    Only the displacements the body's constraints allow (``body.velocity_basis``) vary.
    Raises ``RuntimeError`` if Newton does not reach a relative residual ``tol``.
    """
    validate(params)
    if memory not in MEMORY_LIMITS:
        raise ValueError(f"memory must be one of {MEMORY_LIMITS}, got {memory!r}")
    with jax.enable_x64(True):
        X, residual, jac, load_scale = _newton_parts(body, loading, form, memory)
        p = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), params)
        B = np.asarray(body.velocity_basis)
        q = jnp.zeros(B.shape[1])
        scale = float(load_scale(p)) or 1.0
        r = residual(q, p)
        for _ in range(max_iter):
            norm = float(jnp.linalg.norm(r))
            if norm <= tol * scale:
                return X + (B @ np.asarray(q)).reshape(X.shape)
            dq = jnp.linalg.lstsq(jac(q, p), -r)[0]
            step = 1.0
            while True:
                q_try = q + step * dq
                r_try = residual(q_try, p)
                better = float(jnp.linalg.norm(r_try)) < norm
                if (better and bool(jnp.all(jnp.isfinite(r_try)))) or step < 1e-4:
                    break
                step *= 0.5
            q, r = q_try, r_try
        raise RuntimeError(
            f"static equilibrium ({memory} memory) not reached: residual "
            f"{float(jnp.linalg.norm(r)) / scale:.3g} after {max_iter} Newton steps"
        )
