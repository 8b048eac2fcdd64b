"""``nanogel`` subcommands of the network scenes: ``stretch``, ``creep``, ``weibull``,
``rate-sweep``: their options and what the commands share. The commands themselves are
in ``stretch_cli.py``, ``stress_cli.py`` (creep, weibull) and ``rate_cli.py``.

Each writes a run folder (``--out``, default ``runs/<command>``): ``run.json`` (the
command and its options), ``parts/*.npz`` (finished realisations, written as they finish,
so ``--resume`` loses at most the ones in flight), ``result.json`` (parameters, versions,
seeds, the numbers), ``result.npz`` (the arrays) and PNG plots. All options are checked
before anything is compiled or written.

``--units`` picks the reading of the stated and reported speeds, stresses and times
(:mod:`nanogel_jax.units`): the stated ones are converted to the model's reading before
anything runs, the reported ones back into the chosen reading; ``result.json`` records
the reading, its unit labels and the factors (model value = stated value x factor).
``params`` in ``result.json`` are the values the model ran with (its own reading).
"""

from __future__ import annotations

import argparse
import dataclasses

from .. import units
from ..cli_core import add_model_options
from .samples import add_realisation_options, from_option, identical_groups, independence_note

# Defaults are stated in the reading of --units, by default units.DEFAULT_UNITS = "bond"
# (docs/model.md, Units: V in d/tau_bond, sigma/kappa_bond; tau_bond = 6 tau, kappa_bond =
# kappa/6). The pulling speed of `nanogel stretch` is Stretch.speed's default, the
# publication's 1e-3 d/tau_bond (1.67e-4 d/tau).
# Applied stresses (sigma/kappa_bond) of `nanogel creep` / `weibull`: 0.05 .. 0.14 kappa; a
# probe of the 8x10 sample (P = 0.8, horizon 1e4 steps) broke none of 2 at 0.07 kappa and
# both at 0.10 kappa (docs/scenes.md).
DEFAULT_STRESSES = (0.30, 0.36, 0.42, 0.48, 0.54, 0.60, 0.66, 0.72, 0.78, 0.84)
# Realisations run together by `nanogel stretch`, `creep` and `weibull`: on a 2-core CPU
# a batch of 32 12x15 samples gives about twice the per-sample throughput of one
# (docs/performance.md).
DEFAULT_BATCH = 32
# Speeds of `nanogel rate-sweep`: the publication's range, 1e-4 .. 1e-2 d/tau_bond.
DEFAULT_RATES = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)


def sweep_values(v, default):
    return list(v) if v else list(default)


def check_distinct(name: str, values) -> None:
    """Refuse a sweep that repeats a value of ``--name``."""
    if len(set(values)) != len(values):
        raise ValueError(f"--{name} values must be distinct, got {values}")


def check_params(params, **sweeps):
    """Validate ``params`` with every swept value (ValueError names the field and range)."""
    from ..params import validate

    for name, values in sweeps.items():
        check_distinct(name, values)
        for v in values:
            validate(params.replace(**{name: v}))


def units_record(args, params) -> dict:
    """The reading of ``--units`` for ``result.json``: name, labels, factors to the model;
    and the integrator preset of a pull where it is not the default (with
    ``draw_substeps`` where it is not the preset's, whose validation then does not apply)
    and its preparation (``--prepare-with``)."""
    from ..presets import PRESETS, VALIDATION

    record = {"units": args.units, "unit_labels": units.labels(args.units),
              "unit_factors_to_model": units.factors(args.units, params)}
    name = getattr(args, "preset", "default")
    if name != "default":
        record["preset"] = {"name": name, "validation": VALIDATION[name],
                            "prepare_with": getattr(args, "prepare_with", "default")}
        if getattr(args, "draw_substeps", None) not in (None, PRESETS[name]["draw_substeps"]):
            record["preset"]["draw_substeps"] = args.draw_substeps  # not the validated draws
    return record


class Notes:
    """Notes on a sweep's points whose realisations are not independent samples."""

    def __init__(self):
        self.by_point: dict[str, str] = {}

    def add(self, point: str, arrays, seeds) -> None:
        if "prepared_as" in arrays:  # parts of older runs lack it
            note = independence_note(arrays["prepared_as"], seeds)
            if note:
                self.by_point[point] = note

    def record(self) -> dict:
        return {"not_independent": self.by_point} if self.by_point else {}

    def show(self) -> None:
        for point, note in self.by_point.items():
            print(f"note ({point}): {note}")


def sweep_point(folder, name: str, samples, model, params, seeds, run, bar, steps: int):
    """One point of a sweep, kept as part ``name`` of the run folder: the realisations
    ``seeds`` of ``samples`` run by ``run(state) -> arrays``, with ``prepared_as``
    (:func:`~nanogel_jax.scenes.samples.identical_groups`) added; under ``--resume`` a
    finished part is read back instead, the progress bar advanced by its ``steps``."""
    from .. import io

    def compute():
        state = samples.batch(model, params, seeds)
        return {**run(state), "prepared_as": identical_groups(state)}

    arrays, resumed = io.sweep_part(folder, name, compute)
    if resumed and bar:
        bar.update(steps)
    return arrays


def progress_bar(args, total, desc):
    if not args.progress:
        return False
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", desc=desc)


def stretch_config(args, speed: float | None = None):
    """The :class:`Stretch` of the options (``speed``: one of a rate sweep's ``--speed``
    values, else ``--speed``), stated in the reading of ``--units``; its refusals name
    the options."""
    from .stretch import Stretch

    try:
        return Stretch(speed=args.speed if speed is None else speed, units=args.units,
                       max_strain=args.max_strain, record_strain=args.record_strain,
                       confirm_strain=args.confirm_strain, keep_fractured=args.keep_fractured,
                       chunk_records=getattr(args, "frame_every", Stretch.chunk_records))
    except ValueError as exc:
        message = str(exc).replace("chunk_records", "frame_every")
        for name in ("speed", "max_strain", "record_strain", "confirm_strain",
                     "frame_every"):
            message = message.replace(name, "--" + name.replace("_", "-"))
        raise ValueError(message) from None


# --- parser ----------------------------------------------------------------------------


def _units_option(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("units")
    g.add_argument("--units", choices=units.UNITS, default=units.DEFAULT_UNITS,
                   help="reading of the stated and reported speeds, stresses and times "
                   "(--speed, --stress, results): bond = the publication's kappa is the "
                   "inter-unit bond stiffness kappa_inter (tau_bond = (kappa/kappa_inter) "
                   "tau, sigma/kappa_bond, V in d/tau_bond); intra = kappa is the "
                   "intra-unit stiffness (tau = 1/(mu kappa), sigma/kappa, V in d/tau); "
                   "the model parameters (--dt, --kappa, --kT, ...) stay in the model's "
                   "units (docs/model.md, Units)")


def add_scene_options(p: argparse.ArgumentParser, sweep: tuple[str, ...], seeds: int,
            sweep_defaults: dict[str, str] | None = None, preset: bool = False,
            start_from: bool = True) -> None:
    add_model_options(p, sweep=sweep, sweep_defaults=sweep_defaults, preset=preset)
    g = p.add_argument_group("realisations and run folder")
    add_realisation_options(g, seeds, "independent realisations per point (own "
                            "preparation and notch)")
    if start_from:
        from_option(g)
    g.add_argument("--out", default=None, help="run folder (default runs/<command>)")
    g.add_argument("--resume", action="store_true",
                   help="continue the run in --out (same command and options)")
    g.add_argument("--overwrite", action="store_true",
                   help="clear --out first (only a folder holding nothing but the files runs "
                   "write) and start again")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar")
    g.add_argument("--memory-budget", type=_memory_size, default=None, metavar="SIZE",
                   help="most memory a batch may use, in bytes or with a unit (8GiB, "
                   "500MB); default: the free memory of the devices (on a CPU, the host's "
                   "available memory). A batch that would need more runs as smaller ones "
                   "(the numbers do not depend on it)")


def _memory_size(text: str) -> int:
    from .. import memory

    try:
        return memory.parse_size(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def fitted_batch(args, model, requested: int, together: tuple[int, str, str] | None = None
                 ) -> int:
    """``requested`` realisations per batch, fewer where their compiled run would not fit
    in ``--memory-budget`` (default: the free memory of the local devices); each
    realisation counts :func:`~nanogel_jax.memory.run_bytes` of its state
    (``Model.state_bytes``, counted without building or compiling anything). Says so when
    it cuts the batch. ``together = (n, whose, lower)``: ``n`` realisations (``whose``,
    e.g. "of one P") must share a batch; fewer fitting is refused, advising ``lower``."""
    import jax
    import jax.numpy as jnp

    from .. import memory

    per = memory.run_bytes(model.state_bytes(jnp.dtype(jnp.result_type(float)).itemsize))
    devices = jax.local_devices()
    budget = args.memory_budget
    if budget is None:
        budget = memory.devices_free_bytes(devices)
    try:
        n = memory.batch_that_fits(requested, per, budget, len(devices))
    except ValueError as exc:
        raise ValueError(f"--memory-budget: {exc}") from None
    if together is not None and n < together[0]:
        size, whose, lower = together
        raise ValueError(f"the {size} realisations {whose} are pulled together, and only {n} "
                         f"fit in the memory budget; {lower} or raise --memory-budget")
    if n < requested:
        print(f"memory: {requested} realisations together would need about "
              f"{requested * per / memory.GIB:.3g} GiB of the {budget / memory.GIB:.3g} GiB "
              f"budget; batches of {n} ({per / 2**20:.3g} MiB each)")
    return n


def _stretch_options(p: argparse.ArgumentParser, speeds: tuple[float, ...] | None = None
                     ) -> None:
    """The options of :class:`Stretch`; ``speeds``: ``--speed`` takes several values
    (a rate sweep), defaulting to these."""
    from .stretch import Stretch

    g = p.add_argument_group("stretch")
    speed = config_field(Stretch, "speed")
    if speeds is None:
        g.add_argument("--speed", type=float, default=speed.default,
                       help=speed.metadata["help"])
    else:
        g.add_argument("--speed", type=float, action="append", default=None,
                       help=f"{speed.metadata['help']} (repeatable; default "
                       f"{list(speeds)}, see the description)")
    for name in ("max_strain", "record_strain", "confirm_strain"):
        f = config_field(Stretch, name)
        g.add_argument("--" + name.replace("_", "-"), type=type(f.default), default=f.default,
                       help=f.metadata["help"])
    g.add_argument("--keep-fractured", action="store_true",
                   help=config_field(Stretch, "keep_fractured").metadata["help"])
    _preset_option(g, "pull")


def config_field(config: type, name: str) -> dataclasses.Field:
    """Field ``name`` of a scene configuration (``Stretch``, ``Creep``): the default and
    the help line (``metadata["help"]``) of its option have their one home there."""
    return next(f for f in dataclasses.fields(config) if f.name == name)


def _preset_option(g, phase: str) -> None:
    from ..presets import PREPARE_WITH, PRESETS, VALIDATION, describe

    g.add_argument("--preset", choices=list(PRESETS), default="default",
                   help=f"integrator of the {phase}: "
                   + "; ".join(describe(n) for n in PRESETS)
                   + "; every preset prepares the sample with the default (see "
                   "--prepare-with). Validation: "
                   + " ".join(f"{v}." for v in VALIDATION.values()).replace("%", "%%"))
    g.add_argument("--prepare-with", choices=PREPARE_WITH, default="default",
                   help="integrator of the preparation under --preset fast or faster: "
                   "default = RK4, dt = 0.01, so the pull starts from the network a "
                   "default pull of the same seed starts from; preset = the preset's own "
                   "integrator and dt over the same duration in tau (500 Euler steps for "
                   "fast), cheaper, the prepared bonds those of the default, the "
                   "positions apart by Euler's error (its validation is in --preset's)")


def register(sub) -> None:
    from ..cli import Formatter, command_help
    from ..presets import PRESETS
    from .creep import CHECK_TAU, HORIZON_TAU, Creep, creep_config
    from .rate_cli import rate_sweep_command
    from .stress_cli import creep_command, weibull_command
    from .stretch import Stretch
    from .stretch_cli import stretch_command

    p = sub.add_parser("stretch", formatter_class=Formatter, help=command_help("stretch"))
    add_scene_options(p, sweep=("P",), seeds=8, preset=True)
    _units_option(p)
    _stretch_options(p)
    p.add_argument("--paired", action="store_true",
                   help="the same seeds for every P (paired comparison over realisations)")
    p.add_argument("--batch-size", type=int, default=DEFAULT_BATCH,
                   help="most realisations pulled together: the P values go into one batch "
                   "while their seeds fit (the numbers do not depend on it)")
    g = p.add_argument_group("trajectory and movie of the first realisation of every P "
                             "(before the pull and at every chunk end)")
    g.add_argument("--trajectory", action="store_true",
                   help="write its frames to trajectory_P<P>.<format>, which OVITO opens "
                   "(needs pip install 'nanogel_jax[files]')")
    g.add_argument("--trajectory-format", choices=("extxyz", "gsd"), default="extxyz",
                   help="extxyz: extended XYZ (ASE, OVITO), nodes with their unit and "
                   "bond counts; gsd: HOOMD's GSD (OVITO, gsd), nodes and the bonds "
                   "themselves (intra, stable, labile)")
    g.add_argument("--movie", action="store_true",
                   help="write its frames as an animated GIF, movie_P<P>.gif")
    g.add_argument("--frame-every", type=int, default=Stretch.chunk_records,
                   help="records between frames (the pull runs in chunks of this many "
                   "records: also the granularity of its progress and of a fractured "
                   "realisation leaving it; the numbers of every record do not depend on it)")
    p.set_defaults(func=stretch_command)

    for name, func in (("creep", creep_command), ("weibull", weibull_command)):
        p = sub.add_parser(name, formatter_class=Formatter, help=command_help(name))
        add_scene_options(p, sweep=("P", "stress"), seeds=8, preset=True,
                sweep_defaults={"stress": f"{list(DEFAULT_STRESSES)}, see the description"})
        _units_option(p)
        g = p.add_argument_group("constant stress")
        presets = {n: creep_config(n) for n in PRESETS if n != "default"}
        g.add_argument("--horizon", type=int, default=None,
                       help=f"{config_field(Creep, 'horizon').metadata['help']} (default "
                       f"{HORIZON_TAU:g} tau: {Creep.horizon} steps of dt 0.01; "
                       + ", ".join(f"{c.horizon} under --preset {n}"
                                   for n, c in presets.items()) + ")")
        g.add_argument("--check-every", type=int, default=None,
                       help=f"{config_field(Creep, 'check_every').metadata['help']} "
                       f"(default every {CHECK_TAU:g} tau at most: {Creep.check_every} "
                       "steps of dt 0.01; " + ", ".join(f"{c.check_every} under --preset {n}"
                                                         for n, c in presets.items()) + ")")
        _preset_option(g, "loading")
        g.add_argument("--batch-size", type=int, default=DEFAULT_BATCH,
                       help="realisations run together: the realisations of every P and "
                       "stress go through one batch of this many, a fractured one's place "
                       "taken by the next (the numbers do not depend on it)")
        p.set_defaults(func=func)
        p.description = (f"stress values default to {list(DEFAULT_STRESSES)} (sigma = "
                         "applied edge force / H0, units kappa_bond, or kappa with --units "
                         "intra)")

    p = sub.add_parser("rate-sweep", formatter_class=Formatter,
                       help=command_help("rate-sweep"))
    add_scene_options(p, sweep=("P",), seeds=4, preset=True,
                      sweep_defaults={"P": "[0.8, 1.0]"})
    _units_option(p)
    _stretch_options(p, speeds=DEFAULT_RATES)
    p.set_defaults(func=rate_sweep_command)
    p.description = (f"speeds default to {list(DEFAULT_RATES)} d/tau_bond (d/tau with --units "
                     "intra), P to [0.8, 1.0]; one batch (one horizon) per speed")
