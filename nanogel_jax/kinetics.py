r"""Bell kinetics of the inter-unit bonds: rates in log space and one stochastic step.

Rupture (docs/model.md s.2), tension :math:`F_t = \max(0, \kappa_t(r - a/(2r^2)))`:

.. math:: \log K_r = \log\nu_t + \frac{r_0 F_t}{kT} - U_{0,t},\qquad
          \nu_t = \sqrt{\kappa_t / m}

(:math:`U_{0,t}` in units of kT). Reform of a broken bond, published form
(``reform_law="published"``, detailed balance for a Hookean spring)

.. math:: \log K_f = \log K_{f0,t} + \frac{\kappa_t (r - \Delta)(r_0 - (r - \Delta)/2)}{kT}

or the form consistent with the LSM potential (``reform_law="consistent"``)

.. math:: \log K_f = \log K_{f0,t} + \frac{r_0 F_t - (U(r) - U(\Delta))}{kT},

for which :math:`\log K_r - \log K_f = \log(\nu_t/K_{f0,t}) + (U(r) - U(\Delta))/kT - U_{0,t}`.

Per-step probabilities. Default ``scheme="exact"``: a bond is a two-state Markov
chain, so after :math:`\Delta t` it is connected with probability
:math:`\pi + (b_0 - \pi)e^{-(K_r + K_f)\Delta t}`, :math:`\pi = K_f/(K_r + K_f)`:

.. math:: p_{break} = (1 - \pi)(1 - e^{-(K_r+K_f)\Delta t}),\quad
          p_{form} = \pi (1 - e^{-(K_r+K_f)\Delta t}).

Option ``scheme="published"``: :math:`p = 1 - e^{-K\Delta t}` for each rate alone,
which flips fast pairs on and off every step (docs/model.md s.2). Everything is computed
from log rates with ``expm1``/``log_sigmoid``, so nothing overflows in float32.

The random draw of slot ``s`` at step ``n`` is ``uniform(fold_in(key, n))[s]``, so
chunked, resumed and batched runs draw the same numbers.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import draws, potentials
from .params import Params
from .potentials import take
from .state import NONFINITE_RATES, BondTable
from .switches import MODEL

SCHEMES = MODEL["scheme"].choices
REFORM_LAWS = MODEL["reform_law"].choices
# log(K dt) above which 1 - exp(-K dt) == 1 in float64 already; clipping there is exact.
_LOG_KDT_MAX = 30.0
_PRIORITY_STREAM = 0x9A1


def tension(r, kappa_b):
    r""":math:`F_t = \max(0, \kappa_b (r - a/(2r^2)))`, the pulling force of a bond."""
    return jnp.maximum(0.0, -potentials.lsm_force(r, kappa_b))


def log_rupture_rate(r, labile, params: Params):
    r""":math:`\log K_r = \log\nu + r_0 F_t/kT - U_{0,t}` for bond type ``labile``."""
    U0 = jnp.where(labile, params.U0_labile, params.U0_stable)
    log_nu = 0.5 * jnp.log(params.kappa_inter / params.mass)
    return log_nu + params.r0 * tension(r, params.kappa_inter) / params.kT - U0


def _log_prefactor(params: Params):
    r""":math:`\log K_{f0}` of labile and stable bonds (``-inf`` where the prefactor is 0)."""
    def log_or_minus_inf(x):
        positive = x > 0
        return jnp.where(positive, jnp.log(jnp.where(positive, x, 1.0)), -jnp.inf)

    return log_or_minus_inf(params.reform_labile), log_or_minus_inf(params.reform_stable)


def log_reform_rate(r, labile, params: Params, reform_law: str = "published"):
    r""":math:`\log K_f` of a broken bond (``-inf`` where the prefactor is zero)."""
    log_nu = 0.5 * jnp.log(params.kappa_inter / params.mass)
    k = params.kappa_inter
    if reform_law == "published":
        x = r - 1.0
        expo = k * x * (params.r0 - 0.5 * x) / params.kT
    elif reform_law == "consistent":
        dU = potentials.lsm_energy(r, k) - potentials.lsm_energy(1.0, k)
        expo = (params.r0 * tension(r, k) - dU) / params.kT
    else:
        raise ValueError(f"reform_law must be one of {REFORM_LAWS}, got {reform_law!r}")
    log_pref_l, log_pref_s = _log_prefactor(params)
    # the logs are taken on the scalars; each slot only selects its type's constant
    return jnp.where(labile, log_nu + log_pref_l, log_nu + log_pref_s) + expo


def _log_one_minus_exp_neg_exp(z):
    r""":math:`\log(1 - e^{-e^z})`, stable for all z (tiny z: :math:`\approx z`)."""
    zc = jnp.minimum(z, _LOG_KDT_MAX)
    small = zc < -15.0
    return jnp.where(small, zc - 0.5 * jnp.exp(jnp.minimum(zc, -15.0)),
                     jnp.log(-jnp.expm1(-jnp.exp(jnp.maximum(zc, -15.0)))))


def log_step_probabilities(log_kr, log_kf, dt, scheme: str = "exact"):
    """Log-probabilities ``(log p_break, log p_form)`` of one step of length ``dt``."""
    log_dt = jnp.log(dt)
    if scheme == "exact":
        log_k = jnp.logaddexp(log_kr, log_kf)
        log_relax = _log_one_minus_exp_neg_exp(log_k + log_dt)
        return (jax.nn.log_sigmoid(log_kr - log_kf) + log_relax,
                jax.nn.log_sigmoid(log_kf - log_kr) + log_relax)
    if scheme == "published":
        return (_log_one_minus_exp_neg_exp(log_kr + log_dt),
                _log_one_minus_exp_neg_exp(log_kf + log_dt))
    raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")


def step_probabilities(log_kr, log_kf, dt, scheme: str = "exact"):
    """Probabilities ``(p_break, p_form)`` in [0, 1] for one step of length ``dt``."""
    lb, lf = log_step_probabilities(log_kr, log_kf, dt, scheme)
    return jnp.exp(lb), jnp.exp(lf)


def slot_probabilities(r, bonds: BondTable, params: Params, scheme: str, reform_law: str):
    """``(p_break, p_form)`` of every slot at pair distances ``r``."""
    log_kr = log_rupture_rate(r, bonds.labile, params)
    log_kf = log_reform_rate(r, bonds.labile, params, reform_law)
    return step_probabilities(log_kr, log_kf, params.dt, scheme)


def _relaxation(log_kdt):
    r""":math:`1 - e^{-K\Delta t}` from :math:`\log(K\Delta t)` (clipped where it is 1)."""
    return -jnp.expm1(-jnp.exp(jnp.minimum(log_kdt, _LOG_KDT_MAX)))


def event_probability(r, connected, bonds: BondTable, params: Params, scheme: str,
                      reform_law: str, reform: bool = True):
    r"""Probability of this step's event of every slot: break if connected, else form.

    The same law as :func:`step_probabilities`, evaluated once per slot for the event
    that can happen (the compiled loop's hot path), with three transcendentals per slot
    and overflow-free. Exact scheme, with :math:`d = \log K_r - \log K_f`,
    :math:`m = \max(\log K_r, \log K_f)` and :math:`e = e^{-|d|} \le 1`:

    .. math:: \frac{K_{event}}{K_r + K_f} = \frac{[\pm d > 0] + [\pm d \le 0]\,e}{1 + e},
              \qquad (K_r + K_f)\Delta t = e^{m + \log\Delta t}(1 + e)

    (sign + for a connected slot, - for a broken one), then
    :math:`p = \text{share}\,(1 - e^{-(K_r + K_f)\Delta t})`.
    """
    log_kr = log_rupture_rate(r, bonds.labile, params)
    log_dt = jnp.log(params.dt)
    if not reform:  # no reformation at all: rupture is a plain Poisson clock
        return _relaxation(log_kr + log_dt)
    log_kf = log_reform_rate(r, bonds.labile, params, reform_law)
    if scheme == "exact":
        d = log_kr - log_kf  # +inf where K_f = 0
        e = jnp.exp(-jnp.abs(d))
        favoured = jnp.where(connected, d > 0, d <= 0)  # the event's rate is the larger
        share = jnp.where(favoured, 1.0, e) / (1.0 + e)
        m = jnp.maximum(log_kr, log_kf)
        kdt = jnp.exp(jnp.minimum(m + log_dt, _LOG_KDT_MAX)) * (1.0 + e)
        return share * -jnp.expm1(-kdt)
    return _relaxation(jnp.where(connected, log_kr, log_kf) + log_dt)


def formation_priority(key, step, n_slots: int):
    """``priority()``: this step's seeded formation priority of every slot, ``uint32[C]``
    (lower goes first), an independent stream of the step's draws."""
    return lambda: draws.hash_bits(key, step, n_slots, _PRIORITY_STREAM)


def accept_formations(proposed, connected, bonds: BondTable, inter_valence: int, priority):
    r"""Formation proposals allowed by the valence cap at both ends of each slot.

    Free valence is counted before this step's events: :math:`f_n = v - c_n` at node
    :math:`n` with :math:`c_n` connected bonds. A proposal is *viable* when both of its
    nodes have :math:`f > 0` (a full partner refuses, so its proposal uses up nothing).
    At each node the viable proposals are ranked by ``priority()`` (a seeded uint32 per
    slot, :func:`formation_priority`; ``None``: slot order), ties broken by slot index,
    one order shared by both ends, and the first
    :math:`f_n` are accepted; a bond forms where both ends accept. The globally first
    viable proposal is first at both of its nodes, so whenever a pair may form, at least
    one bond forms in the step (no pair is refused for ever), and no node exceeds the
    cap. Refused proposals try again at the next step.
    """
    M, Np = bonds.incident.shape
    pad1 = jnp.zeros(1, jnp.int32)
    free = inter_valence - sum(take(jnp.concatenate([connected.astype(jnp.int32), pad1]),
                                    bonds.incident[m]) for m in range(M))
    viable = proposed & (take(free, bonds.i) > 0) & (take(free, bonds.j) > 0)
    viable_at = [take(jnp.concatenate([viable, jnp.zeros(1, bool)]), bonds.incident[m])
                 for m in range(M)]
    prio = jnp.zeros(bonds.capacity, jnp.uint32) if priority is None else priority()
    prio_at = [take(jnp.concatenate([prio, jnp.zeros(1, prio.dtype)]), bonds.incident[m])
               for m in range(M)]
    slot_at = [bonds.incident[m] for m in range(M)]
    ok_at = []
    for m in range(M):  # rank of entry m among the node's viable proposals
        ahead = sum((viable_at[k] & ((prio_at[k] < prio_at[m])
                                     | ((prio_at[k] == prio_at[m]) & (slot_at[k] < slot_at[m]))))
                    .astype(jnp.int32) for k in range(M) if k != m)
        ok_at.append(viable_at[m] & (ahead < free))
    ok_flat = jnp.concatenate(ok_at)  # entry m of node n at m * Np + n
    return (viable & take(ok_flat, bonds.rank_i * Np + bonds.i)
            & take(ok_flat, bonds.rank_j * Np + bonds.j))


def materialise(flags):
    r"""``flags`` (bool), computed once however many kernels read them.

    XLA fuses cheap elementwise producers into every consumer, so without this the
    draws, the probabilities and the valence logic behind a flag are recomputed in each
    kernel that reads it (the four RK4 force stages among them: 2x the kinetics cost).
    A square root is exact on {0, 1} and counts as expensive, which XLA never
    duplicates; ``optimization_barrier`` does not help, it is removed before fusion on
    the CPU (benchmarks/NOTES.md).
    """
    return jnp.sqrt(flags.astype(jnp.float32)) > 0.5


def materialise_pair(a, b):
    """``(a, b)`` (bool), computed in one kernel however many kernels read them: as
    :func:`materialise`, the square root of :math:`a + 2b` (0, 1, 1.41 or 1.73, decoded
    exactly). The event flags and the non-finite flags of the probabilities come from
    one kernel, so the probabilities are not recomputed for the finiteness check."""
    y = jnp.sqrt(a.astype(jnp.float32) + 2.0 * b.astype(jnp.float32))
    return (y > 0.5) & ((y < 1.2) | (y > 1.6)), y > 1.2


def kinetics_step(
    bonds: BondTable,
    r,
    u,
    params: Params,
    *,
    inter_valence: int,
    scheme: str = "exact",
    reform_law: str = "published",
    reform: bool = True,
    priority=None,
    batch_axis: str | None = None,
):
    """One stochastic kinetics step of every slot given pair distances ``r`` and draws ``u``.

    A connected bond breaks with ``p_break`` (and always once stretched past ``r_cut``);
    a broken or candidate pair closer than ``r_cut`` forms with ``p_form`` if the valence
    cap allows it at both ends (only when ``reform``; :func:`accept_formations` with
    ``priority``, see :func:`formation_priority`). Returns ``(bonds, error_bits)``.

    ``batch_axis``: name of the ``vmap`` axis this runs under, if any; the valence logic
    is then skipped when no member of the batch has an event (one branch for the batch).
    """
    connected = bonds.connected()
    p = event_probability(r, connected, bonds, params, scheme, reform_law, reform)
    event, nonfinite = materialise_pair(u < p, ~jnp.isfinite(p))
    finite = ~jnp.any(nonfinite)
    breaks = connected & (event | (r >= params.r_cut))
    proposed = bonds.occupied & ~connected & (r < params.r_cut) & event if reform else None

    def outcome(stays):
        stays = materialise(stays)
        return stays.astype(bonds.weight.dtype), bonds.bonded | stays

    def update(_):
        stays = connected & ~breaks
        if reform:
            stays = stays | accept_formations(proposed, connected, bonds, inter_valence,
                                              priority)
        return outcome(stays)

    # Events are rare: most steps skip the valence logic (the same outcome without
    # events: every connected slot stays). A real branch for one realisation; under
    # vmap a batched predicate would run both sides, so the batch votes as one.
    changed = jnp.any(breaks | proposed) if reform else jnp.any(breaks)
    if batch_axis is not None:
        changed = jax.lax.psum(changed.astype(jnp.int32), batch_axis) > 0
    weight, bonded = jax.lax.cond(changed, update, lambda _: outcome(connected), None)
    error = jnp.where(finite, 0, NONFINITE_RATES).astype(jnp.int32)
    return bonds.replace(weight=weight, bonded=bonded), error
