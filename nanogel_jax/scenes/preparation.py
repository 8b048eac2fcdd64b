r"""``nanogel preparation``: what the preparation leaves of a sample, per P.

Per realisation, before and after the preparation (docs/model.md s.3): the bond count
:math:`n_0` of the built network and :math:`n` after the equilibration, the surviving
fraction :math:`n / n_0`, the stable and labile counts, the measured stable fraction
(``observables.stable_fraction``), the labile saturation :math:`s`
(``observables.labile_saturation``), the connected bonds joining different rows
(:func:`_inter_row_bonds`, before and after) and whether the sample is disconnected (no
bonded path between its edges). The equilibration does not depend on P (every bond is
labile until the types are drawn), so it runs once for all P; ``result.json`` holds the
numbers under ``per_P``.
"""

from __future__ import annotations

import numpy as np

from .. import io
from .cli import add_scene_options, check_params
from .samples import check_seeds, notch_option


def preparation_stats(args) -> int:
    """``nanogel preparation``: bonds surviving the equilibration, P and s after it."""
    import jax

    from .. import simulate
    from ..cli_core import model_and_params, vars_for_manifest
    from ..model import init_state
    from ..observables import get as observable
    from ..state import bond_counts, stack_states
    from .prepare import default_equilibration_steps, default_notch, finish_preparation, unloaded

    model, params = model_and_params(args)
    Ps = list(args.P) if args.P else [params.P]
    seeds = [args.seed0 + o for o in check_seeds(args)]
    check_params(params, P=Ps)
    folder = io.open_run_folder(args.out or "runs/preparation", "preparation",
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    initial = stack_states([init_state(model, s) for s in seeds])
    n0 = np.asarray(bond_counts(initial.bonds)["total"])
    inter_row0 = _inter_row_bonds(model, initial)
    # prepare() split in its two halves: the equilibration does not depend on P (every
    # bond is labile until the types are drawn), so it runs once for all P.
    n_eq = (default_equilibration_steps(model) if args.n_equilibrate is None
            else args.n_equilibrate)
    notch = default_notch(model) if notch_option(args) is None else notch_option(args)
    free = unloaded(model)
    equilibrated = simulate.run(free, initial, params, n_eq)[0] if n_eq else initial
    per_P = {}
    for P in Ps:
        p = params.replace(P=P)
        state = finish_preparation(model, equilibrated, p, notch)
        counts = {k: np.asarray(v) for k, v in bond_counts(state.bonds).items()}
        obs = observable(("labile_saturation", "stable_fraction", "fractured"))
        per_member = {k: np.asarray(jax.vmap(lambda st, f=f, p=p: f(model, st, p))(state))
                      for k, f in obs.items()}
        sat, frac, apart = (per_member[k] for k in obs)
        inter_row = _inter_row_bonds(model, state)
        per_P[f"{P:g}"] = {
            "initial_bonds": n0, "bonds_after": counts["total"],
            "surviving_fraction": counts["total"] / n0, "stable": counts["stable"],
            "labile": counts["labile"], "stable_fraction": frac, "labile_saturation": sat,
            "disconnected": apart, "inter_row_bonds": inter_row,
            "inter_row_bonds_initial": inter_row0,
        }
    result = {"command": "preparation", "versions": io.versions(), "params": params.to_dict(),
              "sample": f"{model.topology.rows}x{model.topology.cols}", "seeds": seeds,
              "n_equilibrate": n_eq,
              "per_P": {P: {k: np.asarray(v).tolist() for k, v in e.items()}
                        for P, e in per_P.items()}}
    io.write_json(folder / io.RESULT, result)
    for P, e in per_P.items():
        print(f"P = {P}: {np.mean(e['initial_bonds']):.1f} initial bonds, "
              f"{np.mean(e['surviving_fraction']):.3f} survive {n_eq} steps; P measured "
              f"{np.mean(e['stable_fraction']):.3f}, saturation "
              f"{np.mean(e['labile_saturation']):.3f}; inter-row bonds "
              f"{np.mean(e['inter_row_bonds_initial']):.1f} -> {np.mean(e['inter_row_bonds']):.1f};"
              f" {int(np.sum(e['disconnected']))}/{len(seeds)} disconnected (no bonded path "
              "between the edges)")
    return 0


def _inter_row_bonds(model, state) -> np.ndarray:
    """Connected bonds joining units of different rows, per realisation (rows fall apart
    into chains when these break)."""
    from ..lattice import N_PERIM

    cols = model.topology.cols
    row_i = np.asarray(state.bonds.i) // N_PERIM // cols
    row_j = np.asarray(state.bonds.j) // N_PERIM // cols
    connected = np.asarray(state.bonds.connected())
    return np.sum(connected & (row_i != row_j), axis=-1)


def register(sub) -> None:
    from ..cli import Formatter, command_help

    p = sub.add_parser("preparation", formatter_class=Formatter,
                       help=command_help("preparation"))
    add_scene_options(p, sweep=("P",), seeds=8, start_from=False)
    p.set_defaults(func=preparation_stats)
