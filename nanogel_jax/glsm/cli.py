"""``nanogel`` subcommands of the gLSM scenes: ``glsm-creep``, ``glsm-relax``, ``glsm-hexagon``.

The main CLI calls :func:`register` with its subparsers. Each subcommand writes
``result.json`` (options, versions, energy form, measured numbers, curves) a
PNG of strain or holding force versus t/tau_R into the run folder ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses

from ..cli_core import add_out_option
from ..io import open_run_folder, versions, write_json, write_npz
from .options import (
    DEFAULT_FORM,
    DEFAULT_INTEGRATOR,
    DEFAULTS,
    ENERGY_FORMS,
    INTEGRATOR_NAMES,
    MODES,
)

_HELP = {
    "c0": "elastic shear modulus c0",
    "c0_star": "relaxing modulus c0* of the memory",
    "K": "bulk modulus K",
    "tau_R": "relaxation time tau_R (units T0)",
    "lambda_perp": "slit confinement H/H0",
    "rho0": "mass density rho0",
    "H0": "undeformed thickness H0",
    "zeta": "nodal friction rate (0: docs/model.md's undamped equation)",
    "load": "load magnitude (nodal force; pressure per edge length for hexagon bulk)",
    "dt": "time step (units T0)",
}


def _common(parser: argparse.ArgumentParser, t_end: float, n_records: int) -> None:
    for name, default in DEFAULTS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float,
                            default=default, help=_HELP[name])
    parser.add_argument("--energy-form", choices=ENERGY_FORMS, default=DEFAULT_FORM,
                        help="energy density form")
    parser.add_argument("--integrator", choices=INTEGRATOR_NAMES, default=DEFAULT_INTEGRATOR,
                        help="time integrator")
    parser.add_argument("--t-end", type=float, default=t_end, help="duration in units of tau_R")
    parser.add_argument("--n-records", type=int, default=n_records, help="recorded samples")
    add_out_option(parser, None)


def _params(args):
    from .params import GelParams

    return GelParams(**{name: getattr(args, name) for name in DEFAULTS})


def _options(args) -> dict:
    return {k: v for k, v in vars(args).items()
            if k not in ("out", "func", "config", "overwrite")}




def _run_creep(args, kind: str) -> int:
    from .. import plotting
    from . import scenes

    folder = open_run_folder(args.out, args.command, _options(args),
                             overwrite=args.overwrite)
    params = _params(args)
    result = scenes.creep(kind, args.mode, params, t_end=args.t_end, n_records=args.n_records,
                          form=args.energy_form, integrator=args.integrator)
    write_json(folder / "result.json", {"command": args.command, "options": _options(args),
                                        "params": dataclasses.asdict(params),
                                        "versions": versions(),
                                        **{k: v for k, v in result.items() if k != "x"}})
    write_npz(folder / "positions.npz", t=result["t"], x=result["x"])
    plotting.plot_creep(result, folder / "strain.png")
    print(f"{result['scene']}: final strain {result['strain'][-1]:.6g}, relaxed equilibrium "
          f"{result['strain_relaxed']:.6g}; wrote {folder}")
    return 0


def _run_relax(args) -> int:
    from .. import plotting
    from . import scenes

    folder = open_run_folder(args.out, args.command, _options(args),
                             overwrite=args.overwrite)
    params = _params(args)
    result = scenes.relaxation(args.mode, params, held_strain=args.strain, t_end=args.t_end,
                               n_records=args.n_records, form=args.energy_form,
                               integrator=args.integrator)
    write_json(folder / "result.json", {"command": args.command, "options": _options(args),
                                        "params": dataclasses.asdict(params),
                                        "versions": versions(), **result})
    plotting.plot_relaxation(result, folder / "force.png")
    print(f"{result['scene']}: relaxed fraction {result['relaxed_fraction']:.4f}, "
          f"tau_fit/tau_R {result['tau_fit_over_tau_R']:.4f}; wrote {folder}")
    return 0


def register(subparsers) -> None:
    """Add ``glsm-creep``, ``glsm-relax`` and ``glsm-hexagon`` to ``subparsers``.

    Each sets ``func(args) -> exit code`` as its default.
    """
    from ..cli import Formatter as fmt
    from ..cli import command_help
    creep = subparsers.add_parser("glsm-creep", formatter_class=fmt,
                                  help=command_help("glsm-creep"))
    creep.add_argument("--mode", choices=MODES, default="shear", help="load mode")
    _common(creep, t_end=300.0, n_records=600)
    creep.set_defaults(func=lambda a: _run_creep(a, "element"), command="glsm-creep")

    relax = subparsers.add_parser("glsm-relax", formatter_class=fmt,
                                  help=command_help("glsm-relax"))
    relax.add_argument("--mode", choices=MODES, default="shear", help="strain mode")
    relax.add_argument("--strain", type=float, default=None,
                       help="held strain (default: 0.207 shear, 0.718 bulk = A/A0 - 1)")
    _common(relax, t_end=10.0, n_records=500)
    relax.set_defaults(func=_run_relax, command="glsm-relax")

    hexagon = subparsers.add_parser("glsm-hexagon", formatter_class=fmt,
                                    help=command_help("glsm-hexagon"))
    hexagon.add_argument("--mode", choices=MODES, default="shear", help="load mode")
    _common(hexagon, t_end=300.0, n_records=600)
    hexagon.set_defaults(func=lambda a: _run_creep(a, "hexagon"), command="glsm-hexagon")
