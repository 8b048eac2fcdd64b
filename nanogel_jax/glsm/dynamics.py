r"""Second-order nodal dynamics of a gLSM body with memory, scanned by the package's one
scan core (:func:`nanogel_jax.driver.scan_blocks`).

Equation of motion per node (docs/model.md section 5), summed over its elements, with
the lumped mass :math:`m_n = \rho_0 H_0 \sum_{e\ni n} A_0^e/3`:

.. math::
    m_n \ddot x_n = f_n(x, \theta, \varphi) + f^{ext}_n(x) - m_n \zeta \dot x_n,\qquad
    \tau_R\dot\theta = -\theta + \Gamma(x),\qquad \tau_R\dot\varphi = -\varphi + \log J(x).

Constraints (pinned components, nodes moving together) restrict the velocities to
:math:`\dot x = B\dot q`; the constrained acceleration is
:math:`\ddot x = B(B^T M B)^{-1}B^T (f + f^{ext}) - \zeta\dot x`.

Errors inside the compiled loop are a code in the carry (the state freezes at the
last good step); :func:`simulate` turns a non-zero code into
:class:`GelSimulationError`.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import integrators
from ..driver import scan_blocks
from . import verlet
from .energy import DEFAULT_FORM, check_form, make_forces
from .geometry import ReferenceGeometry, gamma, gather, jacobian
from .options import DEFAULT_INTEGRATOR, INTEGRATOR_NAMES
from .params import GelParams, validate
from .state import GelState

# error bitmask carried through the loop: one bit per non-finite quantity, one for J <= 0
OK = 0
ERROR_QUANTITIES = {1: "positions x", 2: "velocities v", 4: "memory theta", 8: "memory phi"}
INVERTED = 16


class GelSimulationError(RuntimeError):
    """A gLSM run stopped: a quantity became non-finite or an element inverted."""


@dataclasses.dataclass(frozen=True, eq=False)
class Body:
    """Static description of a body: mesh, lumped masses and constraints (not traced).

    Attributes:
      name: what the body is (recorded in results).
      geom: undeformed geometry (:class:`ReferenceGeometry`).
      n_nodes: number of nodes ``N``.
      inverse_mass: :math:`B(B^T \\hat M B)^{-1}B^T`, ``(2N, 2N)`` numpy, with
        :math:`\\hat M` the lumped nodal areas (divide by :math:`\\rho_0 H_0` for the
        constrained inverse mass).
      velocity_basis: allowed-velocity basis :math:`B`, ``(2N, k)`` numpy.
    """

    name: str
    geom: ReferenceGeometry
    n_nodes: int
    inverse_mass: np.ndarray
    velocity_basis: np.ndarray


def make_body(name: str, geom: ReferenceGeometry, velocity_basis: np.ndarray | None = None):
    """A :class:`Body` from its geometry and allowed-velocity basis ``B`` ``(2N, k)``.

    ``None`` means unconstrained (``B = I``); ``k = 0`` holds every node fixed.
    """
    n = int(geom.nodal_area.shape[0])
    basis = np.eye(2 * n) if velocity_basis is None else np.asarray(velocity_basis, float)
    if basis.ndim != 2 or basis.shape[0] != 2 * n:
        raise ValueError(f"velocity_basis must have shape (2N={2 * n}, k), got {basis.shape}")
    mass = np.repeat(np.asarray(geom.nodal_area, np.float64), 2)
    if basis.shape[1] == 0:
        inverse = np.zeros((2 * n, 2 * n))
    else:
        inverse = basis @ np.linalg.solve(basis.T @ (mass[:, None] * basis), basis.T)
    return Body(name=name, geom=geom, n_nodes=n, inverse_mass=inverse, velocity_basis=basis)


@dataclasses.dataclass(frozen=True, eq=False)
class Loading:
    """Static shape of the external load; its magnitude is ``GelParams.load``.

    Attributes:
      name: what the load is.
      dead: fixed nodal force directions ``(N, 2)`` (force = load * dead), or None.
      pressure_edges: boundary edges ``(P, 2)`` (counter-clockwise node pairs) under
        an outward follower pressure ``load`` per unit current edge length, or None:
        :math:`f_i = f_j = \\tfrac{p}{2}(e_y, -e_x)`, :math:`e = x_j - x_i`.
    """

    name: str
    dead: np.ndarray | None = None
    pressure_edges: np.ndarray | None = None


def make_external_force(loading: Loading, n_nodes: int):
    """Build ``external_force(x, params) -> (N, 2)``; absent terms are not compiled."""

    def external_force(x, params):
        f = jnp.zeros((n_nodes, 2), x.dtype)
        if loading.dead is not None:
            f = f + params.load * jnp.asarray(loading.dead, x.dtype)
        if loading.pressure_edges is not None:
            i, j = np.asarray(loading.pressure_edges).T
            e = x[j] - x[i]
            half = 0.5 * params.load * jnp.stack([e[:, 1], -e[:, 0]], axis=-1)
            f = f.at[i].add(half).at[j].add(half)
        return f

    return external_force


def memory_target(geom: ReferenceGeometry):
    r"""Build ``target(x, params) -> (Gamma(x) (E,3,3), log J(x) (E,))``, the memory's
    fixed point."""

    def target(x, params):
        x_el = gather(x, geom)
        return gamma(x_el), jnp.log(jacobian(x_el, geom.two_A0, params.lambda_perp))

    return target


def make_acceleration(body: Body, loading: Loading, form: str = DEFAULT_FORM):
    """Build ``acceleration(t, x, v, theta, phi, params) -> (N, 2)`` (constrained, with
    friction)."""
    forces = make_forces(form)
    external = make_external_force(loading, body.n_nodes)
    geom = body.geom

    def acceleration(t, x, v, theta, phi, params):
        total = forces(x, theta, phi, geom, params) + external(x, params)
        inverse = jnp.asarray(body.inverse_mass, x.dtype)
        a = (inverse @ total.reshape(-1)).reshape(x.shape) / (params.rho0 * params.H0)
        return a - params.zeta * v

    return acceleration


def make_vector_field(body: Body, loading: Loading, form: str = DEFAULT_FORM):
    """Build ``vector_field(t, y, params) -> dy/dt`` (a :class:`GelState` of rates)."""
    acceleration = make_acceleration(body, loading, form)
    target = memory_target(body.geom)

    def vector_field(t, y, params):
        gamma_x, log_J = target(y.x, params)
        return GelState(
            x=y.v,
            v=acceleration(t, y.x, y.v, y.theta, y.phi, params),
            theta=(gamma_x - y.theta) / params.tau_R,
            phi=(log_J - y.phi) / params.tau_R,
        )

    return vector_field


def make_step(body: Body, loading: Loading, form: str = DEFAULT_FORM, integrator: str = "rk4"):
    """Build ``step(t, y, params) -> y`` advancing by ``params.dt`` with the named integrator."""
    check_form(form)
    if integrator == "verlet":
        acceleration = make_acceleration(body, loading, form)
        target = memory_target(body.geom)
        return lambda t, y, p: verlet.step(acceleration, target, t, y, p, p.dt)
    if integrator not in INTEGRATOR_NAMES:
        raise ValueError(f"integrator must be one of {INTEGRATOR_NAMES}, got {integrator!r}")
    solver = integrators.get(integrator)
    vector_field = make_vector_field(body, loading, form)
    return lambda t, y, p: solver.step(vector_field, t, y, p, p.dt,
                                       solver.init(vector_field, t, y, p))


def initial_state(body: Body, params: GelParams, x0=None) -> GelState:
    r"""Rest state: :math:`\dot x = 0`, :math:`\theta = \Gamma^0`,
    :math:`\varphi = \log\lambda_\perp`.

    ``x0`` ``(N, 2)`` (default: the undeformed positions) places the nodes after an
    instantaneous deformation; the memory still holds the undeformed relaxed state.
    """
    geom = body.geom
    X = np.zeros((body.n_nodes, 2))
    X[np.asarray(geom.elements)] = np.asarray(geom.X_el)
    x = X if x0 is None else np.asarray(x0, np.float64)
    if x.shape != X.shape:
        raise ValueError(f"x0 must have shape {X.shape}, got {x.shape}")
    dtype = geom.two_A0.dtype
    return GelState(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(X.shape, dtype),
        theta=geom.gamma0,
        phi=jnp.full(geom.two_A0.shape, jnp.log(jnp.asarray(params.lambda_perp, dtype))),
    )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RunStatus:
    """Outcome of a run: ``code`` (0 ok; else a bitmask: 1 x, 2 v, 4 theta, 8 phi
    non-finite, 16 an element inverted, J <= 0), the step at which it first happened
    (-1 if none) and, for an inversion, the element."""

    code: jax.Array
    step: jax.Array
    element: jax.Array


def _check(y: GelState, geom: ReferenceGeometry, params: GelParams):
    """Error code of a candidate state and the element with the smallest J."""
    fields = (y.x, y.v, y.theta, y.phi)
    code = jnp.int32(OK)
    for bit, a in zip(ERROR_QUANTITIES, fields, strict=True):
        code = code | jnp.where(jnp.all(jnp.isfinite(a)), 0, bit).astype(jnp.int32)
    J = jacobian(gather(y.x, geom), geom.two_A0, params.lambda_perp)
    worst = jnp.argmin(J).astype(jnp.int32)
    code = jnp.where((code == OK) & ~(J[worst] > 0), INVERTED, code)
    return code, worst


@functools.lru_cache(maxsize=64)
def make_simulator(
    body: Body,
    loading: Loading,
    form: str = DEFAULT_FORM,
    integrator: str = DEFAULT_INTEGRATOR,
    n_records: int = 100,
    record_every: int = 10,
):
    """Build ``run(params, y0) -> (states, status)``, jitted and not raising.

    ``states`` stacks ``n_records + 1`` :class:`GelState` (the initial one, then one
    every ``record_every`` steps). After an error the state freezes at the last
    good step and ``status`` says what and when. Safe under ``vmap``.
    """
    step = make_step(body, loading, form, integrator)
    geom = body.geom

    def run(params, y0):
        def one_step(carry, _):
            y, n, status = carry
            candidate = step(n * params.dt, y, params)
            code, worst = _check(candidate, geom, params)
            fresh = (status.code == OK) & (code != OK)
            status = RunStatus(
                code=jnp.where(fresh, code, status.code),
                step=jnp.where(fresh, n + 1, status.step),
                element=jnp.where(fresh & (code == INVERTED), worst, status.element),
            )
            keep = status.code != OK
            y = jax.tree_util.tree_map(lambda old, new: jnp.where(keep, old, new), y, candidate)
            return (y, n + 1, status), None

        status0 = RunStatus(jnp.int32(OK), jnp.int32(-1), jnp.int32(-1))
        carry0 = (y0, jnp.int32(0), status0)
        (_, _, status), states, _ = scan_blocks(one_step, lambda c: (c, c[0]), carry0, None,
                                                n_records, record_every)
        states = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), y0, states)
        return states, status

    return jax.jit(run)


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Recorded run: times ``(R,)``, stacked states (leading axis ``R``) and status."""

    times: np.ndarray
    states: GelState
    status: RunStatus


def describe_failure(status: RunStatus, params: GelParams, integrator: str) -> str:
    """Human-readable report of a non-zero ``status`` (step, time, quantity)."""
    code, step = int(status.code), int(status.step)
    t = step * float(params.dt)
    where = f"at step {step} (t = {t:.6g}, t/tau_R = {t / float(params.tau_R):.6g})"
    if code == INVERTED:
        what = f"element {int(status.element)} inverted (J <= 0)"
    else:
        what = "non-finite " + ", ".join(q for bit, q in ERROR_QUANTITIES.items() if code & bit)
    return (
        f"gLSM run stopped {where}: {what}, integrator {integrator!r}, dt = {float(params.dt):g}."
        " Reduce dt (see the stable-dt table in docs/glsm.md) or the load."
    )


def simulate(
    body: Body,
    loading: Loading,
    params: GelParams,
    n_steps: int,
    record_every: int = 10,
    *,
    form: str = DEFAULT_FORM,
    integrator: str = DEFAULT_INTEGRATOR,
    y0: GelState | None = None,
    check: bool = True,
) -> Trajectory:
    """Validate, run ``n_steps`` steps recording every ``record_every``, and report.

    Raises ``ValueError``/``TypeError`` on bad input before compiling, and
    :class:`GelSimulationError` (step, time, quantity) if the run failed and
    ``check`` is true; with ``check=False`` the status is returned instead.
    """
    validate(params)
    check_form(form)
    if integrator not in INTEGRATOR_NAMES:
        raise ValueError(f"integrator must be one of {INTEGRATOR_NAMES}, got {integrator!r}")
    for name, value in (("n_steps", n_steps), ("record_every", record_every)):
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if n_steps % record_every:
        raise ValueError(
            f"n_steps ({n_steps}) must be a multiple of record_every ({record_every})"
        )
    y0 = initial_state(body, params) if y0 is None else y0
    run = make_simulator(body, loading, form, integrator, n_steps // record_every, record_every)
    states, status = run(params, y0)
    if check and int(status.code) != OK:
        raise GelSimulationError(describe_failure(status, params, integrator))
    times = np.arange(n_steps // record_every + 1) * record_every * float(params.dt)
    return Trajectory(times=times, states=states, status=status)
