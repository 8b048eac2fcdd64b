"""The realisations a scene command starts from: prepared by the command, or read from a
state file written by ``nanogel prepare``.

``nanogel prepare --out FILE`` prepares ``--seeds`` realisations of one P (the
preparation of :mod:`nanogel_jax.scenes.prepare`) and writes them as a state file
(:mod:`nanogel_jax.checkpoint`) whose header also records how they were made: the
options of the sample, the model and every parameter, the seeds, the equilibration
steps and the notch. A scene command given ``--from FILE`` starts every point of its
sweep from those realisations instead of preparing its own, so a 12x15 preparation
is paid once for many runs. The file is refused, with the option named, unless it
holds the command's sample and precision and was prepared with the command's options
(all but those of the load, which preparation does not use: ``--speed``,
``--stress``, ``--dt``, ``--integrator``, ``--preset``) and its P. The command takes
the file's seeds, equilibration and notch; the same options without ``--from``
prepare the same realisations, so both give the same numbers.

Realisations of one point that start from identical prepared networks (the same
positions and bonds: a sample without a notch at P = 1, whose seed draws nothing in the
preparation) are not independent samples; :func:`identical_groups` finds them and the
scenes say so in their output and ``result.json``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cli_core import add_model_options, model_and_params
from ..parameters import NAMES

# Options of the load, which the preparation does not use (it runs unloaded with the
# default integrator of the model's preset): they may differ between the file and the
# scene that starts from it.
LOAD_OPTIONS = frozenset({"speed", "stress", "dt", "integrator", "preset"})
# Options of the realisations themselves: a scene given --from takes the file's.
REALISATION_OPTIONS = ("seeds", "seed0", "n_equilibrate", "notch")
N_EQUILIBRATE_HELP = (
    "unloaded equilibration steps of the preparation (default: 100 for <= 50 units, else "
    "1000; at the default dt = 0.01 that is 1 or 10 tau). The preparation runs at --dt "
    "(at 0.01 under --preset fast or faster), so a smaller --dt shortens it in tau unless "
    "--n-equilibrate is raised with it; the output and result.json state both")
# Options of `nanogel prepare` that say where to write, not how the file was made.
_NOT_RECORDED = frozenset({"func", "out", "overwrite", "command", "config"})


def check_seeds(args) -> list[int]:
    """Check the realisation options (--seeds, --seed0, --n-equilibrate); the seed
    offsets ``0 .. seeds - 1``."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1 (realisations per point), got {args.seeds}")
    if args.seed0 < 0:
        raise ValueError(f"--seed0 must be >= 0, got {args.seed0}")
    if args.n_equilibrate is not None and args.n_equilibrate < 0:
        raise ValueError(f"--n-equilibrate must be >= 0 (0: no equilibration), got "
                         f"{args.n_equilibrate}")
    return list(range(args.seeds))


NOTCH = {"auto": None, "on": True, "off": False}


def add_realisation_options(group, seeds: int, seeds_help: str) -> None:
    """``--seeds``, ``--seed0``, ``--n-equilibrate`` and ``--notch``: the realisations a
    command prepares."""
    group.add_argument("--seeds", type=int, default=seeds, help=seeds_help)
    group.add_argument("--seed0", type=int, default=0, help="first seed")
    group.add_argument("--n-equilibrate", type=int, default=None, help=N_EQUILIBRATE_HELP)
    group.add_argument("--notch", choices=tuple(NOTCH), default="auto",
                       help="notch the bottom row (auto: samples of more than 50 units)")


def notch_option(args) -> bool | None:
    """``--notch``: ``None`` (auto: the sample's default), ``True`` or ``False``."""
    return NOTCH[args.notch]


def network_digests(state) -> np.ndarray:
    """For each member of a batched state, a digest of its network (positions, bond
    slots, weights and types): equal digests, identical networks."""
    import hashlib

    b = state.bonds
    rows = [np.asarray(x).reshape(np.shape(state.step)[0], -1)
            for x in (state.positions, b.i, b.j, b.occupied, b.labile, b.weight)]
    return np.asarray([hashlib.sha256(b"".join(r[m].tobytes() for r in rows)).hexdigest()
                       for m in range(len(rows[0]))])


def groups_of(digests) -> np.ndarray:
    """For each member, the first member with its digest (:func:`network_digests`)."""
    first: dict[str, int] = {}
    return np.asarray([first.setdefault(str(k), m) for m, k in enumerate(digests)])


def identical_groups(state) -> np.ndarray:
    """For each member of a batched state, the first member whose prepared network is
    identical to it (the same positions, bond slots, weights and types); ``arange(B)``
    when all differ."""
    return groups_of(network_digests(state))


def independence_note(groups, seeds) -> str | None:
    """The note on realisations of ``seeds`` prepared identically (``groups`` from
    :func:`identical_groups`); ``None`` when every one is its own."""
    groups = np.asarray(groups)
    shared = [[seeds[m] for m in np.flatnonzero(groups == g)] for g in np.unique(groups)]
    shared = [s for s in shared if len(s) > 1]
    if not shared:
        return None
    return (f"seeds {'; '.join(', '.join(map(str, s)) for s in shared)} start from identical "
            "prepared networks (same positions and bonds): they differ only in the scene's "
            "own kinetic draws, so their spread is not that of independent samples "
            "(--notch on, or P < 1, makes the samples differ)")


class Samples:
    """Where a scene command's realisations come from: its own preparation, or the
    file of ``--from`` (read and checked when made, before anything compiles)."""

    def __init__(self, args, model, Ps):
        self.args, self.file_state, self.record = args, None, None
        path = getattr(args, "from_file", None)
        prepare_with = getattr(args, "prepare_with", "default")
        if path is None:
            self.offsets = check_seeds(args)
            from ..presets import check_prepare_with

            check_prepare_with(getattr(args, "preset", "default"), prepare_with,
                               args.n_equilibrate)
            return
        if prepare_with != "default":
            raise ValueError(f"--prepare-with {prepare_with} and --from {path}: the "
                             "realisations are the file's, prepared by nanogel prepare; "
                             "leave --prepare-with out")
        from ..checkpoint import load_state, read_header

        try:
            header = read_header(path)
        except ValueError as exc:
            raise ValueError(f"--from {exc}") from None
        record = header.get("prepared")
        if record is None:
            raise ValueError(f"--from {path}: the file records no preparation (write one "
                             "with nanogel prepare --out)")
        prepared = record["options"]
        if [float(P) for P in Ps] != [float(prepared["P"])]:
            raise ValueError(f"--from {path}: the file was prepared at P = {prepared['P']}; "
                             f"--P must be that one value (got {[float(P) for P in Ps]})")
        _check_fits(path, prepared, vars(args))
        for name in REALISATION_OPTIONS:  # the file's realisations, in the manifest too
            setattr(args, name, record["options"][name])
        self.offsets = check_seeds(args)
        self.file_state = load_state(path, model)
        self.record = record
        print(f"--from {path}: {args.seeds} realisations (seeds {args.seed0}.."
              f"{args.seed0 + args.seeds - 1}) prepared at P = {record['options']['P']}; "
              "--seeds, --seed0, --n-equilibrate and --notch are the file's")

    def seeds(self, point: int) -> list[int]:
        """The seeds of sweep point ``point`` (0, 1, ...): each point its own block of
        ``--seeds`` seeds; every point the file's seeds under ``--from``."""
        block = 0 if self.file_state is not None else point * self.args.seeds
        return [self.args.seed0 + block + o for o in self.offsets]

    def preparation(self, model) -> dict:
        """How the realisations were prepared, for the output and ``result.json``: the
        equilibration in steps and in tau (steps x the preparation's dt: a smaller
        ``--dt`` with the default preset shortens it in tau unless ``--n-equilibrate``
        is raised with it), the notch, and the state file where one was given."""
        from ..presets import PRESETS, prepared_by
        from .prepare import default_equilibration_steps, default_notch

        options = vars(self.args) if self.record is None else self.record["options"]
        steps = options["n_equilibrate"]
        steps = default_equilibration_steps(model) if steps is None else steps
        by = prepared_by(options.get("preset", "default"),
                         options.get("prepare_with", "default"))
        if by is None:  # the default preset: the command's own integrator and dt
            integrator = options.get("integrator", PRESETS["default"]["integrator"])
            dt = options.get("dt") or PRESETS["default"]["dt"]
        else:
            integrator, dt, ratio = by
            steps //= ratio
        notch = NOTCH[options["notch"]]
        notch = default_notch(model) if notch is None else notch
        out = {"n_equilibrate_steps": int(steps), "dt": float(dt), "integrator": integrator,
               "duration_tau": float(steps * dt), "notch": notch}
        if self.record is not None:
            out["from_file"] = self.args.from_file
        return out

    def describe(self, model) -> str:
        """One line: the :meth:`preparation`."""
        p = self.preparation(model)
        return (f"preparation: {p['n_equilibrate_steps']} {p['integrator']} steps x dt "
                f"{p['dt']:g} = "
                f"{p['duration_tau']:g} tau unloaded, notch {'on' if p['notch'] else 'off'}"
                + (f", from {p['from_file']}" if "from_file" in p else ""))

    def batch(self, model, params, seeds, offsets=None):
        """The prepared realisations ``seeds`` (P may be per member); from the file of
        ``--from``, its realisations ``offsets`` (default: all of them)."""
        if self.file_state is not None:
            if offsets is None:
                return self.file_state
            import jax

            return jax.tree_util.tree_map(lambda x: x[np.asarray(offsets)], self.file_state)
        return prepared_batch(model, params, seeds, self.args)


def _check_fits(path, prepared: dict, wanted: dict) -> None:
    """Refuse a file prepared with other options than the scene's (see the module
    docstring); the realisation options are the file's, the load options free."""
    skip = LOAD_OPTIONS | set(REALISATION_OPTIONS) | {"P"}
    for name in sorted(prepared):
        if name in skip or name not in wanted or prepared[name] == wanted[name]:
            continue
        flag = "--" + (name if name in NAMES else name.replace("_", "-"))
        if isinstance(prepared[name], bool):
            raise ValueError(f"--from {path}: the file was prepared "
                             f"{'with' if prepared[name] else 'without'} {flag}, this "
                             f"command {'gives' if wanted[name] else 'does not give'} it")
        raise ValueError(f"--from {path}: the file was prepared with {flag} "
                         f"{prepared[name]}, this command has {wanted[name]}")


def prepared_batch(model, params, seeds, args):
    """Independent realisations ``seeds`` prepared with ``params`` (P may be per member)."""
    from ..model import init_state
    from ..presets import preparation
    from ..state import stack_states
    from .prepare import default_equilibration_steps, prepare

    state = stack_states([init_state(model, s) for s in seeds])
    n_eq = default_equilibration_steps(model) if args.n_equilibrate is None \
        else args.n_equilibrate
    # under a preset, the default integrator unless --prepare-with preset
    # (nanogel_jax/presets.py)
    model, params, n_eq = preparation(getattr(args, "preset", "default"),
                                      getattr(args, "prepare_with", "default"), model,
                                      params, n_eq)
    # prepare() equilibrates on the model's own cached unloaded twin: one compile for
    # every point of a sweep
    return prepare(model, state, params, n_equilibrate=n_eq, notch=notch_option(args))


# --- nanogel prepare ---------------------------------------------------------------------


def _prepare(args) -> int:
    from ..checkpoint import save_state
    from ..state import bond_counts

    model, params = model_and_params(args)
    samples = Samples(args, model, [params.P])
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise FileExistsError(f"--out {out} exists (give --overwrite to replace it)")
    seeds = samples.seeds(0)
    state = samples.batch(model, params, seeds)
    options = {k: v for k, v in vars(args).items() if k not in _NOT_RECORDED}
    options["P"] = float(params.P)
    save_state(out, model, state, prepared={"options": options, "seeds": seeds})
    counts = {k: np.asarray(v) for k, v in bond_counts(state.bonds).items()}
    print(f"{len(seeds)} realisations of {model.topology.rows}x{model.topology.cols} at "
          f"P = {float(params.P):g}: bonds per realisation {counts['total'].tolist()} "
          f"(stable {counts['stable'].tolist()}, labile {counts['labile'].tolist()})")
    note = independence_note(identical_groups(state), seeds)
    if note:
        print(f"note: {note}")
    print(samples.describe(model))
    print(f"wrote {out} (scenes start from it with --from {out})")
    return 0


def register(sub) -> None:
    from ..cli import Formatter, command_help

    p = sub.add_parser("prepare", formatter_class=Formatter, help=command_help("prepare"))
    add_model_options(p)
    g = p.add_argument_group("realisations and file")
    add_realisation_options(g, 8, "realisations (own preparation and notch each)")
    g.add_argument("--out", required=True, help="state file to write (.npz)")
    g.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.set_defaults(func=_prepare)
    p.description = ("Prepares the realisations once and saves them; nanogel stretch, creep, "
                     "weibull and rate-sweep start from the file with --from FILE (same "
                     "sample, precision, model options and P; the load options --speed, "
                     "--stress, --dt, --integrator, --preset may differ).")


def from_option(group) -> None:
    """``--from FILE`` for a scene command's realisation options."""
    group.add_argument("--from", dest="from_file", metavar="FILE", default=None,
                       help="start from the realisations of a state file written by nanogel "
                       "prepare instead of preparing them (every point of the sweep starts "
                       "from them; the file's seeds, equilibration and notch)")
