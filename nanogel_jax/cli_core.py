"""Core subcommands: ``demo`` (build, prepare, step, count, draw) and ``draw``.

Model options shared by every network command are added by :func:`add_model_options`
and turned into a ``Model`` and ``Params`` by :func:`model_and_params`.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING

from . import io
from .parameters import DEFAULTS, HELP, NAMES, SCENE_SET
from .presets import PRESETS, under_presets
from .switches import MODEL, SAMPLE

PRESET_SWITCHES = tuple(name for name, s in MODEL.items() if s.preset)

if TYPE_CHECKING:  # the options are built from parameters.py, without loading JAX
    from .params import Params


def add_model_options(p: argparse.ArgumentParser, sweep: tuple[str, ...] = (),
                      sweep_defaults: dict[str, str] | None = None,
                      preset: bool = False) -> None:
    """Sample, model switches and every ``Params`` field as options (defaults shown),
    but those a scene sets from its configuration (``parameters.SCENE_SET``).

    Fields named in ``sweep`` accept several values (``--P 0.8 --P 1.0``).
    """
    for title, table in (("sample", SAMPLE), ("model", MODEL)):
        g = p.add_argument_group(title)
        for name, switch in table.items():
            _add_switch(g, name, switch)
    g.add_argument("--x64", action="store_true", help="run in float64")
    g = p.add_argument_group("parameters")
    for name in NAMES:
        if name in SCENE_SET:
            continue
        multi = name in sweep
        # --dt: None stands for the default of the integrator preset (0.01; 0.02 fast)
        unset = multi or name == "dt"
        g.add_argument(
            f"--{name}", type=float, action="append" if multi else "store",
            default=None if unset else DEFAULTS[name],
            help=HELP[name] + _default_text(name, multi, sweep_defaults or {}, preset),
        )


def _add_switch(g, name: str, switch) -> None:
    """The option of one entry of ``switches.py``: a choice, a number, or a flag (which
    turns a ``False`` default on, a ``True`` default off)."""
    flag = switch.option(name)
    if isinstance(switch.default, bool):  # given: the other value
        g.add_argument(flag, action="store_true", help=switch.help)
    elif switch.choices is not None:
        g.add_argument(flag, choices=switch.choices, default=switch.default, help=switch.help)
    elif switch.preset:  # None stands for the integrator preset's value
        g.add_argument(flag, type=type(switch.default), default=None, help=switch.help + (
            f" (default {PRESETS['default'][name]}; {under_presets(name)})"))
    else:
        g.add_argument(flag, type=type(switch.default), default=switch.default,
                       help=switch.help)


def switch_values(args) -> dict:
    """The sample and model choices of parsed options by their names in ``switches.py``
    (a flag's value read back to the switch it sets)."""
    out = {}
    for name, switch in {**SAMPLE, **MODEL}.items():
        value = getattr(args, switch.option(name).lstrip("-").replace("-", "_"))
        out[name] = (value != switch.default) if isinstance(switch.default, bool) else value
    return out


def _default_text(name: str, multi: bool, sweep_defaults: dict[str, str],
                  preset: bool) -> str:
    """The default a parameter option's help states: a swept one's list (the command's
    ``sweep_defaults``, else the Params default), ``--dt`` the integrator's (and the fast
    preset's where the command has one)."""
    if multi:
        return f" (repeatable; default {sweep_defaults.get(name, DEFAULTS[name])})"
    if name == "dt":
        return f" (default {DEFAULTS['dt']:g}" + (f"; {under_presets('dt')})" if preset
                                                  else ")")
    return ""


def model_and_params(args, loading: str = "free", **overrides):
    """``(Model, Params)`` from parsed options (swept fields take their first value).

    Every option is checked first (:func:`check_model_options`), so a refused command
    compiles nothing and writes nothing. ``--r_cut`` sets both the traced cut-off
    (``Params.r_cut``) and the static one of the topology (the initial bonds and the
    candidate pairs), so the two always agree.
    """
    import jax

    from .model import make_model

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    from .presets import check_preset

    preset = check_preset(getattr(args, "preset", "default"), args.integrator, args.dt)
    from .params import Params

    values = {}
    for name in (n for n in NAMES if n not in SCENE_SET):
        v = getattr(args, name)
        values[name] = (v[0] if v else DEFAULTS[name]) if isinstance(v, list) or v is None else v
    if args.dt is None:
        values["dt"] = preset["dt"]
    params = Params(**values)
    integrator = preset["integrator"] if args.integrator == "rk4" else args.integrator
    check_model_options(args, params, integrator)
    options = switch_values(args)
    for name in PRESET_SWITCHES:
        if options[name] is None:
            options[name] = preset[name]
    rows, cols = options.pop("rows"), options.pop("cols")
    options.update(integrator=integrator, loading=loading, r_cut=float(params.r_cut),
                   **overrides)
    model = make_model(rows, cols, **options)
    return model, params


def check_model_options(args, params: Params, integrator: str | None = None) -> None:
    """Refuse, with one ``ValueError`` naming the option, the sample, model and parameter
    values that cannot run (before anything is compiled or written); ``integrator``
    defaults to ``--integrator``."""
    from . import stability
    from .params import validate

    integrator = integrator or args.integrator

    validate(params)
    if not (math.isfinite(args.row_gap) and args.row_gap > 0):
        raise ValueError(f"--row-gap must be a finite number > 0, got {args.row_gap}")
    if not (math.isfinite(args.skin) and args.skin >= 0):
        raise ValueError(f"--skin must be a finite number >= 0, got {args.skin}")
    if not params.dt < stability.dt_limit(integrator, params.kappa, params.mobility):
        limit = stability.describe_limit(integrator, params.kappa, params.mobility, True)
        raise ValueError(f"--dt {params.dt:g} is beyond {limit}; the run would diverge")


def _demo(args) -> int:
    import numpy as np

    from . import plotting
    from .lattice import bond_census, initial_bonds
    from .model import init_state
    from .params import validate
    from .scenes.prepare import prepare
    from .simulate import run
    from .state import bond_counts

    model, params = model_and_params(args)
    validate(params)
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    # about 10 records: the largest divisor of --steps not above steps // 10
    record_every = max(d for d in range(1, max(1, args.steps // 10) + 1) if args.steps % d == 0)
    folder = io.open_run_folder(args.out, "demo", vars_for_manifest(args),
                                overwrite=args.overwrite)
    topo = model.topology
    reading = "intra springs count" if topo.intra_counts else "intra springs not counted"
    print(f"sample {topo.rows}x{topo.cols}: {topo.n_units} units, {topo.n_nodes} nodes, "
          f"{topo.n_intra} intra springs; inter-unit valence {topo.inter_valence} per "
          f"perimeter node ({reading})")
    print("initial bonds by length and direction:")
    for k, v in bond_census(topo, initial_bonds(topo, args.seed)).items():
        print(f"  {k:24s} {v}")
    t0 = time.perf_counter()
    state = prepare(model, init_state(model, args.seed), params)
    prepared = {k: int(v) for k, v in bond_counts(state.bonds).items()}
    print(f"after preparation (P = {params.P}): {prepared}  [{time.perf_counter() - t0:.1f} s]")
    t0 = time.perf_counter()
    state, traj = run(model, state, params, args.steps, record_every=record_every,
                      observables=("time", "n_total", "n_stable", "n_labile"), progress=True)
    wall = time.perf_counter() - t0
    final = {k: int(v) for k, v in bond_counts(state.bonds).items()}
    print(f"after {args.steps} {model.integrator.upper()} steps: {final}  [{wall:.1f} s, "
          f"{args.steps / wall:.0f} steps/s incl. compile]")
    ax = plotting.draw_sample(model, state, title=f"{topo.rows}x{topo.cols}, P = {params.P}, "
                              f"t = {args.steps * params.dt:g} tau")
    png = folder / "sample.png"
    plotting.save(ax, png)
    io.write_json(folder / io.RESULT, {
        "params": params.to_dict(), "seed": args.seed, "steps": args.steps,
        "versions": io.versions(), "bonds_after_preparation": prepared, "bonds_final": final,
        "record": {k: np.asarray(v) for k, v in traj.records.items()},
    })
    print(f"wrote {png} and {folder / io.RESULT}")
    return 0


def _draw(args) -> int:
    from . import plotting
    from .model import init_state
    from .scenes.prepare import prepare

    model, params = model_and_params(args)
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    folder = io.open_run_folder(args.out, "draw", vars_for_manifest(args), resume=True)
    state = init_state(model, args.seed)
    if not args.unprepared:
        state = prepare(model, state, params)
    png = folder / f"sample_seed{args.seed}.png"
    plotting.save(plotting.draw_sample(model, state, title=f"{model.topology.rows}x"
                                       f"{model.topology.cols}, P = {params.P}"), png)
    print(f"wrote {png}")
    return 0


# Options a manifest leaves out at these values: a run folder whose manifest lacks them
# ran with these values (every pair could form a labile bond; the model's units; no
# trajectory file nor movie; realisations prepared by the command itself), so it resumes with them
# and refuses any other.
IMPLICIT_OPTIONS = {"chemistry": "any", "units": "intra", "preset": "default",
                    "trajectory": False, "trajectory_format": "extxyz", "movie": False,
                    "frame_every": 5,
                    "from_file": None, "memory_budget": None, "draw_substeps": 1}


def vars_for_manifest(args) -> dict:
    """The options that define a run (for the run folder's manifest and --resume);
    those of :data:`IMPLICIT_OPTIONS` only where they differ from its values."""
    from .presets import PRESETS

    options = dict(vars(args))
    preset = PRESETS.get(options.get("preset", "default"), PRESETS["default"])
    for name in ("dt", *PRESET_SWITCHES):  # the preset's values, as numbers
        if name in options and options[name] is None:
            options[name] = preset[name]
    return {k: v for k, v in options.items()
            if k not in ("func", "out", "resume", "overwrite", "command", "progress", "config")
            and not (k in IMPLICIT_OPTIONS and v == IMPLICIT_OPTIONS[k])}


def add_out_option(p: argparse.ArgumentParser, default: str | None) -> None:
    """``--out`` (the run folder; required without a default) and ``--overwrite`` of a
    command that runs once into its folder."""
    if default is None:
        p.add_argument("--out", required=True, help="run folder (created)")
    else:
        p.add_argument("--out", default=default, help="run folder")
    p.add_argument("--overwrite", action="store_true",
                   help="clear --out first (only a folder holding nothing but the files runs "
                   "write) and run again")


def register(sub) -> None:
    from .cli import Formatter, command_help

    p = sub.add_parser("demo", help=command_help("demo"), formatter_class=Formatter)
    add_model_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=1000, help="RK4 steps after preparation")
    add_out_option(p, "runs/demo")
    p.set_defaults(func=_demo)

    p = sub.add_parser("draw", help=command_help("draw"), formatter_class=Formatter)
    add_model_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--unprepared", action="store_true", help="draw the initial network")
    p.add_argument("--out", default="runs/draw", help="run folder")
    p.set_defaults(func=_draw)
