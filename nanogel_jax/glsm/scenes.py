r"""gLSM scenes of docs/model.md section 5: one element and the hexagonal particle.

Meshes (lengths in :math:`\Delta`): the element is the equilateral triangle
:math:`X_1 = (0,0)`, :math:`X_2 = (1,0)`, :math:`X_3 = (\tfrac12, \tfrac{\sqrt3}{2})`;
the particle is the hexagon of a centre node and six perimeter nodes at angles
:math:`0, 60, \dots, 300^\circ` (a vertex along x), split into six elements
(centre, k, k+1).

Modes and strain measures:

* element shear: nodes 1, 2 pinned, force ``load`` along x on node 3;
  :math:`\varepsilon_{sh} = \tan\gamma = F_{12}/F_{22}`.
* element bulk: force ``load`` on every node, outward from the centroid (free
  body); :math:`\varepsilon_b = A/A_0 - 1`.
* hexagon shear: the two bottom nodes pinned, force ``load`` along x on each of
  the two top nodes, which keep their height and their distance (they move
  together along x); :math:`\varepsilon_{sh} = u_{top}/H`, :math:`H = \sqrt3`.
* hexagon bulk: outward follower pressure ``load`` per unit current edge length
  on the perimeter (free body); :math:`\varepsilon_b = A/A_0 - 1`.
* relaxation: the element deformed at once (memory unchanged) by simple shear
  :math:`\varepsilon_{sh}` or by dilation :math:`A/A_0 = 1 + \varepsilon_b` and held;
  reported is the holding force :math:`-f` (x-component on node 3 in shear, mean
  outward radial component in bulk).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .dynamics import (
    DEFAULT_INTEGRATOR,
    Body,
    Loading,
    initial_state,
    make_body,
    simulate,
)
from .energy import DEFAULT_FORM, check_form, make_forces
from .equilibrium import static_equilibrium
from .geometry import (
    deformation_gradient,
    doubled_area,
    gamma,
    gather,
    jacobian,
    reference_geometry,
)
from .options import MODES
from .params import GelParams, validate

BODIES = ("element", "hexagon")
#: docs/model.md's held strains for the relaxation test.
RELAXATION_STRAIN = {"shear": 0.207, "bulk": 0.718}

SQRT3 = float(np.sqrt(3.0))
TRIANGLE_X = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, SQRT3 / 2]])
TRIANGLE_ELEMENTS = np.array([[0, 1, 2]])
HEXAGON_X = np.array(
    [[0.0, 0.0]] + [[np.cos(k * np.pi / 3), np.sin(k * np.pi / 3)] for k in range(6)]
)
HEXAGON_ELEMENTS = np.array([[0, k, k % 6 + 1] for k in range(1, 7)])
HEXAGON_TOP, HEXAGON_BOTTOM = (2, 3), (5, 6)
HEXAGON_PERIMETER = np.array([[k, k % 6 + 1] for k in range(1, 7)])


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is ``"shear"`` or ``"bulk"``, else raise ``ValueError``."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return mode


def velocity_basis(n_nodes: int, pinned=(), tied_x=(), fixed_y=()) -> np.ndarray:
    """Allowed-velocity basis ``(2N, k)``: ``pinned`` nodes fixed, ``tied_x`` nodes
    sharing one x-velocity, ``fixed_y`` nodes with zero y-velocity."""
    columns = []
    if tied_x:
        c = np.zeros(2 * n_nodes)
        c[[2 * i for i in tied_x]] = 1.0
        columns.append(c)
    for i in range(n_nodes):
        for k in (0, 1):
            if i in pinned or (k == 0 and i in tied_x) or (k == 1 and i in fixed_y):
                continue
            c = np.zeros(2 * n_nodes)
            c[2 * i + k] = 1.0
            columns.append(c)
    return np.stack(columns, axis=1) if columns else np.zeros((2 * n_nodes, 0))


def _dtype_key():
    return jnp.zeros(()).dtype.name


@functools.lru_cache(maxsize=32)
def _body(kind: str, mode: str, dtype: str) -> Body:
    if kind == "element":
        geom = reference_geometry(TRIANGLE_X, TRIANGLE_ELEMENTS, dtype)
        basis = {
            "shear": velocity_basis(3, pinned=(0, 1)),
            "bulk": velocity_basis(3),
            "held": velocity_basis(3, pinned=(0, 1, 2)),
        }[mode]
    else:
        geom = reference_geometry(HEXAGON_X, HEXAGON_ELEMENTS, dtype)
        basis = {
            "shear": velocity_basis(
                7, pinned=HEXAGON_BOTTOM, tied_x=HEXAGON_TOP, fixed_y=HEXAGON_TOP
            ),
            "bulk": velocity_basis(7),
        }[mode]
    return make_body(f"{kind} ({mode})", geom, basis)


def body(kind: str, mode: str) -> Body:
    """The cached :class:`Body` of ``kind`` (element, hexagon) in ``mode`` (shear, bulk;
    ``"held"`` for the element with every node fixed), in the default float dtype."""
    if kind not in BODIES:
        raise ValueError(f"body must be one of {BODIES}, got {kind!r}")
    if not (mode in MODES or (kind == "element" and mode == "held")):
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return _body(kind, mode, _dtype_key())


@functools.lru_cache(maxsize=8)
def loading(kind: str, mode: str) -> Loading:
    """The static :class:`Loading` of the creep scene ``kind``/``mode`` (module docstring)."""
    check_mode(mode)
    if kind == "element":
        dead = np.zeros((3, 2))
        if mode == "shear":
            dead[2] = (1.0, 0.0)
        else:
            r = TRIANGLE_X - TRIANGLE_X.mean(axis=0)
            dead = r / np.linalg.norm(r, axis=1, keepdims=True)
        return Loading(f"element {mode} nodal force", dead=dead)
    if mode == "shear":
        dead = np.zeros((7, 2))
        dead[list(HEXAGON_TOP)] = (1.0, 0.0)
        return Loading("hexagon top-node shear force", dead=dead)
    return Loading("hexagon outward pressure", pressure_edges=HEXAGON_PERIMETER)


def strain(kind: str, mode: str, x) -> np.ndarray:
    """Strain measure of the module docstring for positions ``x`` ``(..., N, 2)`` -> ``(...)``."""
    x = np.asarray(x, np.float64)
    if kind == "element" and mode == "shear":
        F = np.asarray(deformation_gradient(x[..., TRIANGLE_ELEMENTS[0], :], TRIANGLE_X))
        return F[..., 0, 1] / F[..., 1, 1]
    if kind == "hexagon" and mode == "shear":
        top = list(HEXAGON_TOP)
        height = HEXAGON_X[top, 1].mean() - HEXAGON_X[list(HEXAGON_BOTTOM), 1].mean()
        return (x[..., top, 0].mean(-1) - HEXAGON_X[top, 0].mean()) / height
    X, elements = (TRIANGLE_X, TRIANGLE_ELEMENTS) if kind == "element" else (
        HEXAGON_X, HEXAGON_ELEMENTS)
    area = np.asarray(doubled_area(x[..., elements, :])).sum(-1)
    return area / np.asarray(doubled_area(X[elements])).sum() - 1.0


def _steps(params: GelParams, t_end_over_tau: float, n_records: int):
    if not (isinstance(t_end_over_tau, (int, float)) and t_end_over_tau > 0):
        raise ValueError(f"t_end (in units of tau_R) must be > 0, got {t_end_over_tau!r}")
    if not (isinstance(n_records, int) and n_records >= 1):
        raise ValueError(f"n_records must be an integer >= 1, got {n_records!r}")
    wanted = t_end_over_tau * float(params.tau_R) / float(params.dt)
    every = max(1, int(np.ceil(wanted / n_records)))
    return every * n_records, every


def creep(
    kind: str,
    mode: str,
    params: GelParams = GelParams(),
    *,
    t_end: float = 300.0,
    n_records: int = 600,
    form: str = DEFAULT_FORM,
    integrator: str = DEFAULT_INTEGRATOR,
) -> dict:
    """Creep of ``kind`` (element, hexagon) under the constant load of ``mode``.

    ``t_end`` is in units of :math:`\\tau_R`. Returns times, strain, and the strains
    of the two static limits: ``strain_relaxed`` (long-time, memory relaxed; the
    elastic equilibrium the creep approaches) and ``strain_glassy`` (memory frozen).
    """
    validate(params)
    check_mode(mode)
    check_form(form)
    b, load = body(kind, mode), loading(kind, mode)
    n_steps, every = _steps(params, t_end, n_records)
    run = simulate(b, load, params, n_steps, every, form=form, integrator=integrator)
    limits = {
        m: float(strain(kind, mode, static_equilibrium(b, load, params, form=form, memory=m)))
        for m in ("relaxed", "frozen")
    }
    return {
        "scene": f"{kind} {mode} creep",
        "energy_form": form,
        "integrator": integrator,
        "t": run.times,
        "t_over_tau_R": run.times / float(params.tau_R),
        "strain": strain(kind, mode, run.states.x),
        "strain_relaxed": limits["relaxed"],
        "strain_glassy": limits["frozen"],
        "x": np.asarray(run.states.x),
    }


def held_positions(mode: str, held_strain: float) -> np.ndarray:
    """Element positions ``(3, 2)`` after the instantaneous shear or dilation."""
    check_mode(mode)
    if mode == "shear":
        F = np.array([[1.0, held_strain], [0.0, 1.0]])
        return TRIANGLE_X @ F.T
    if not held_strain > -1.0:
        raise ValueError(f"bulk strain A/A0 - 1 must be > -1, got {held_strain!r}")
    centre = TRIANGLE_X.mean(axis=0)
    return centre + np.sqrt(1.0 + held_strain) * (TRIANGLE_X - centre)


@functools.lru_cache(maxsize=4)
def _stacked_forces(form: str):
    forces = make_forces(form)
    return jax.jit(jax.vmap(forces, in_axes=(0, 0, 0, None, None)))


def holding_force(mode: str, x, theta, phi, params: GelParams, form: str):
    """Force that holds the element (``-f``): shear x-force on node 3, or mean
    outward radial force per node in bulk; stacked states -> ``(R,)``."""
    geom = body("element", "held").geom
    hold = -np.asarray(_stacked_forces(form)(x, theta, phi, geom, params))
    if mode == "shear":
        return hold[:, 2, 0]
    r = TRIANGLE_X - TRIANGLE_X.mean(axis=0)
    r_hat = r / np.linalg.norm(r, axis=1, keepdims=True)
    return np.einsum("rnk,nk->r", hold, r_hat) / 3.0


def analytic_holding_force(mode: str, held_strain: float, t, params: GelParams):
    r"""Exact holding force of the stress-free form (any strain) at times ``t``.

    Shear (simple shear :math:`\varepsilon` of node 3 at height :math:`h`):
    :math:`f = H_0 A_0 (c_0 + c_0^* e^{-t/\tau_R})\,\varepsilon / h`.
    Bulk (:math:`x = c + s(X - c)`, :math:`s^2 = 1 + \varepsilon_b`, node distance
    :math:`r_0`): :math:`f = \frac{H_0 A_0}{3 r_0}\big[(c_0 + c_0^* e^{-t/\tau_R})
    (2s - 2/s) + 2K(\log\lambda_\perp + 2\log s)/s\big]`. At small strain the shear
    modulus relaxes from :math:`c_0 + c_0^*` to :math:`c_0` with time constant
    :math:`\tau_R`.
    """
    p = params
    A0, h = SQRT3 / 4, SQRT3 / 2
    kernel = float(p.c0) + float(p.c0_star) * np.exp(-np.asarray(t) / float(p.tau_R))
    if mode == "shear":
        return float(p.H0) * A0 * kernel * held_strain / h
    s = np.sqrt(1.0 + held_strain)
    r0 = 1.0 / SQRT3
    volumetric = 2 * float(p.K) * (np.log(float(p.lambda_perp)) + 2 * np.log(s)) / s
    dU = kernel * (2 * s - 2 / s) + volumetric
    return float(p.H0) * A0 / (3 * r0) * dU


def relaxation(
    mode: str,
    params: GelParams = GelParams(),
    *,
    held_strain: float | None = None,
    t_end: float = 10.0,
    n_records: int = 500,
    form: str = DEFAULT_FORM,
    integrator: str = DEFAULT_INTEGRATOR,
) -> dict:
    """Stress relaxation of the element after an instantaneous held strain.

    ``held_strain`` defaults to docs/model.md's 0.207 (shear) and 0.718 (bulk); ``t_end``
    in units of :math:`\\tau_R`. Returns the holding force, its long-time value from
    the relaxed memory, the relaxed fraction :math:`1 - f_\\infty/f_0`, the time
    constant fitted to the decay, and (stress-free form) the analytic force.
    """
    validate(params)
    check_mode(mode)
    check_form(form)
    eps = RELAXATION_STRAIN[mode] if held_strain is None else float(held_strain)
    b = body("element", "held")
    x0 = held_positions(mode, eps)
    n_steps, every = _steps(params, t_end, n_records)
    y0 = initial_state(b, params, x0)
    run = simulate(b, Loading("held strain"), params, n_steps, every, form=form,
                   integrator=integrator, y0=y0)
    s = run.states
    force = holding_force(mode, s.x, s.theta, s.phi, params, form)
    geom = b.geom
    x_el = gather(jnp.asarray(x0, geom.two_A0.dtype), geom)
    theta_inf = gamma(x_el)[None]
    phi_inf = jnp.log(jacobian(x_el, geom.two_A0, params.lambda_perp))[None]
    f_inf = float(holding_force(mode, s.x[:1], theta_inf, phi_inf, params, form)[0])
    t = run.times
    excess = (force - f_inf) / (force[0] - f_inf)
    window = (t <= 3 * float(params.tau_R)) & (excess > 1e-6)
    slope = np.polyfit(t[window], np.log(excess[window]), 1)[0]
    out = {
        "scene": f"element {mode} stress relaxation",
        "energy_form": form,
        "integrator": integrator,
        "held_strain": eps,
        "t": t,
        "t_over_tau_R": t / float(params.tau_R),
        "force": force,
        "force_relaxed": f_inf,
        "relaxed_fraction": 1.0 - f_inf / float(force[0]),
        "tau_fit_over_tau_R": float(-1.0 / slope / float(params.tau_R)),
    }
    if form == "stress_free":
        analytic = analytic_holding_force(mode, eps, t, params)
        out["force_analytic"] = analytic
        out["max_relative_error"] = float(np.max(np.abs(force - analytic)) / abs(analytic[0]))
    return out
