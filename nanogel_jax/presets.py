r"""Integrator presets of a pull's loading phase.

``default``: classical RK4 at :math:`\Delta t = 0.01\tau` (docs/model.md, section 1).
``fast``: explicit Euler at :math:`\Delta t = 0.02\tau`, float32, 8 times fewer force
evaluations per unit time, each step firing its kinetic events with the random numbers
of the default's two steps it spans (``draw_substeps=2``, ``draws.substep_uniform``).
``faster``: explicit Euler at :math:`\Delta t = 0.04\tau` with the draws of the
default's four steps, 16 times fewer force evaluations. A fast and a default pull of
one seed share their randomness (common random numbers) and differ by the integration
alone until their trajectories part. Under every preset the sample is prepared
(equilibrated, typed, notched) with the default, so a fast pull starts from the network
a default pull of the same seed starts from and the two compare seed by seed; with
``prepare_with="preset"`` (``--prepare-with preset``) it is prepared with the preset
itself over the same duration in tau (:func:`preparation`), which is cheaper: its
samples keep the default preparation's bonds, their positions apart by Euler's error.

Where each preset is validated, against the default on paired seeds (fracture strain
within 5% at a 95% interval, stress below yield within 2% of the peak, p_b(sigma) within
its binomial interval; ``nanogel readings run validation`` and
``benchmarks/designs.py``, docs/reproduction.md, "Validation of the fast setting"):
:data:`VALIDATION`. Every result that used a preset records it with its validation.
"""

from __future__ import annotations

from . import cache

PRESETS = {"default": {"integrator": "rk4", "dt": 0.01, "draw_substeps": 1},
           "fast": {"integrator": "euler", "dt": 0.02, "draw_substeps": 2},
           "faster": {"integrator": "euler", "dt": 0.04, "draw_substeps": 4}}

VALIDATION = {
    "fast": (
        "fast preset (Euler dt = 0.02, float32, kinetic events fired with the draws of "
        "RK4's two steps; preparation with RK4 dt = 0.01), against RK4 on paired seeds: on "
        "8x10 at 3e-4 d/tau over 48 seeds the healing (P = 0.8) fracture strain -0.0% "
        "[-1.9%, +1.9%] (passes; 46 of 48 within 0.025 strain), stress below yield within "
        "0.6% of the peak; at 1.67e-4 d/tau over 32 seeds +1.2% [-2.2%, +4.6%] (passes; "
        "stress within 1.1%) and at 1e-4 over 24 +0.0% [-3.4%, +3.4%] (passes; stress "
        "within 1.8%); against RK4 with compensated sums at 1e-4 d/tau over 16 seeds "
        "+0.6% [-2.8%, +4.0%] (passes; stress within 1.3%), at 1.67e-4 over 32 +0.6% "
        "[-2.5%, +3.8%] (passes; stress within 0.8%), at 5e-5 d/tau over 8 -0.1% "
        "[-0.4%, +0.2%] (passes; stress within 0.4%) and at 1.67e-5 d/tau over 24 +0.3% "
        "[-0.4%, +1.0%] (passes; stress within 1.8%, +0.6% +- 0.3% of the peak averaged "
        "over the records below yield); "
        "at 1.67e-3 d/tau over 16 seeds "
        "+0.5% [-0.4%, +1.3%] (passes) and at "
        "1e-3 over 88 -0.8% [-3.8%, +2.3%] (passes; stress within 0.7%); the "
        "all-stable (P = 1) pull passes at every speed, at RK4's fracture record for "
        "every seed at 3e-4, all but one or two at 1.67e-3, 1.67e-4 and 1e-4 and 79 of "
        "88 at 1e-3, stress within 0.8%; on 12x15 at 1e-3 d/tau over 16 seeds the healing "
        "fracture strain +1.8% [-1.0%, +4.7%] and "
        "the all-stable one +0.0% (both pass); on 12x15 at 1.67e-4 d/tau over 8 seeds "
        "against RK4 with compensated float32 sums of the position updates both pass "
        "(every fracture strain at RK4's record), stress below yield within 1.2% of the "
        "peak (P = 0.8) and 0.4% (P = 1), where against RK4 with plain float32 sums, "
        "whose rounding drifted, the healing stress was 2.3% off; the other figures of "
        "this validation ran with plain float32 sums; at constant stress on 12x15 (6 P x 10 "
        "stresses x 8 seeds, 100 tau) the same outcome for all 480 realisations, so "
        "every p_b equal, fracture times within -0.04 +- 0.31 tau, and, the samples "
        "prepared with the preset itself (--prepare-with preset: 500 Euler steps of 0.02, "
        "validated at constant stress only), again the same 480 outcomes, fracture times "
        "-0.01 +- 0.16 tau from RK4's (docs/reproduction.md, "
        "'Validation of the fast setting')"),
    "faster": (
        "faster preset (Euler dt = 0.04, float32, kinetic events fired with the draws of "
        "RK4's four steps; preparation with RK4 dt = 0.01): within 1% of RK4 on 5x10 at "
        "2e-3 d/tau; on 8x10 at 3e-4, 1.67e-4 and 1e-4 d/tau the all-stable fracture "
        "strain at RK4's record for 47 of 48, 31 of 32 and 23 of 24 paired seeds, its "
        "stress below yield within 1.0% of the peak; the healing (P = 0.8) fracture "
        "strain unresolved by 48 seeds at 3e-4 (-3.2% [-7.9%, +1.5%]; 39 of 48 within "
        "0.025 strain of RK4's, stress below yield within 1.5%); at 1.67e-4 over 32 seeds "
        "(-1.0% [-3.6%, +1.6%]) and 1e-4 over 24 (-0.1% [-3.7%, +3.4%]) it passes, but the "
        "stress below yield, 2.3% and 3.3% of the peak away, is unresolved; on 12x15 at "
        "1e-3 d/tau over 16 seeds the healing fracture strain +1.1% [-0.7%, +3.0%] and the "
        "all-stable one +0.1% [-0.1%, +0.2%] (both pass); at constant stress on 12x15 "
        "(6 P x 10 stresses x 8 seeds, 100 tau) the same outcome for all 480 "
        "realisations, so every p_b equal, fracture times within -0.35 +- 0.97 tau "
        "(docs/reproduction.md, 'Validation of the fast setting')"),
}


def under_presets(key: str) -> str:
    """``"0.02 with --preset fast, 0.04 with --preset faster"``: the value ``key`` of
    every preset but the default, for the help of an option a preset sets."""
    return ", ".join(f"{p[key]:g} with --preset {n}" for n, p in PRESETS.items()
                     if n != "default")


def describe(name: str) -> str:
    """One line on the preset ``name`` for ``--help``."""
    p = PRESETS[name]
    if name == "default":
        return f"default = RK4, dt = {p['dt']:g} tau"
    ratio = round(4 * p["dt"] / PRESETS["default"]["dt"])
    return (f"{name} = explicit Euler, dt = {p['dt']:g} tau ({ratio}x fewer force "
            f"evaluations), its kinetic events fired with the draws of RK4's "
            f"{p['draw_substeps']} steps (--draw-substeps {p['draw_substeps']})")


def check_preset(name: str, integrator: str, dt) -> dict:
    """The preset's ``{"integrator", "dt", "draw_substeps"}``; ``ValueError`` for an
    unknown name or for ``--preset fast`` together with an explicit
    ``--integrator``/``--dt`` (an explicit ``--draw-substeps`` is allowed: ``1`` runs
    the fast integrator with its own draws)."""
    if name not in PRESETS:
        raise ValueError(f"--preset must be one of {sorted(PRESETS)}, got {name!r}")
    if name != "default" and (integrator != PRESETS["default"]["integrator"] or
                              dt is not None):
        raise ValueError(f"--preset {name} sets --integrator {PRESETS[name]['integrator']} "
                         f"and --dt {PRESETS[name]['dt']:g}; leave those two options out")
    return PRESETS[name]


def with_preset(name: str, model, params):
    """``(model, params)`` under the preset ``name``: its integrator and draws on the
    model, its dt on the parameters (``ng.with_preset("fast", model, params)``; prepare
    with what :func:`preparation` gives, as the scenes do)."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
    p = PRESETS[name]
    return (model.replace(integrator=p["integrator"], draw_substeps=p["draw_substeps"]),
            params.replace(dt=p["dt"]))


PREPARE_WITH = ("default", "preset")
"""Integrators of the preparation under a preset (:func:`preparation`)."""


def equilibration_ratio(name: str) -> int:
    """Default steps per step of the preset ``name`` (2 for ``fast``, 4 for ``faster``)."""
    return round(PRESETS[name]["dt"] / PRESETS["default"]["dt"])


def check_prepare_with(name: str, prepare_with: str, n_equilibrate: int | None) -> None:
    """``ValueError`` for an unknown ``--prepare-with``, or for ``--prepare-with preset``
    with an ``--n-equilibrate`` that is not a whole number of the preset's steps."""
    if prepare_with not in PREPARE_WITH:
        raise ValueError(f"--prepare-with must be one of {list(PREPARE_WITH)}, got "
                         f"{prepare_with!r}")
    ratio = equilibration_ratio(name)
    if prepare_with == "preset" and n_equilibrate is not None and n_equilibrate % ratio:
        raise ValueError(
            f"--n-equilibrate counts steps of the default dt = {PRESETS['default']['dt']:g}; "
            f"with --preset {name} --prepare-with preset it must be a multiple of {ratio} "
            f"(whole steps of dt = {PRESETS[name]['dt']:g}), got {n_equilibrate}")


def prepared_by(name: str, prepare_with: str) -> tuple[str, float, int] | None:
    """``(integrator, dt, default steps per step)`` of the preparation under the preset
    ``name`` (:func:`preparation`); ``None`` under the default preset, whose preparation
    runs the command's own integrator and dt."""
    if name == "default":
        return None
    if prepare_with == "preset":
        return PRESETS[name]["integrator"], PRESETS[name]["dt"], equilibration_ratio(name)
    return PRESETS["default"]["integrator"], PRESETS["default"]["dt"], 1


def preparation(name: str, prepare_with: str, model, params, n_equilibrate: int):
    r"""``(model, params, n_steps)`` of the preparation of a command under the preset
    ``name``, whose loading runs ``model`` and ``params``; ``n_equilibrate`` counts
    steps of the default :math:`\Delta t = 0.01\tau` (1000 for a sample of more than
    50 units: 10 tau).

    ``prepare_with="default"``: the default integrator and draws
    (:func:`preparation_model`) for ``n_equilibrate`` steps of the default dt, under every
    preset, so a preset's pull starts from the network a default pull of the same seed
    starts from. ``"preset"``: the preset's own integrator, draws and dt over the same
    duration, :math:`n_\mathrm{eq}\,\Delta t_\mathrm{default} / \Delta t_\mathrm{preset}`
    steps (500 Euler steps of 0.02 for ``fast``); its kinetics draws the random numbers
    of the default's steps it spans, so the bonds break as in the default's preparation
    (every bond table equal on the seeds tested), while the positions differ by Euler's
    error: the two samples are not bit-identical, and an event near its threshold may
    fall otherwise (docs/reproduction.md, "Validation of the fast setting")."""
    check_prepare_with(name, prepare_with, n_equilibrate)
    by = prepared_by(name, prepare_with)
    if by is None:
        return model, params, n_equilibrate
    _, dt, ratio = by
    if prepare_with == "preset":  # the loading's own model and dt
        return model, params, n_equilibrate // ratio
    return preparation_model(model), params.replace(dt=dt), n_equilibrate


def preparation_model(model):
    """``model`` with the default integrator and draws (the preparation of every
    preset), made once per model value and cached (``cache``), so a sweep compiles its
    preparation once."""
    default = PRESETS["default"]
    if model.integrator == default["integrator"] and model.draw_substeps == 1:
        return model
    return cache.cached(model, "presets.preparation", (), lambda: model.replace(
        integrator=default["integrator"], draw_substeps=default["draw_substeps"]))
