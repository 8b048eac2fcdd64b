r"""The publication's experiments (docs/model.md s.3-5) as data, and the runner that runs
them into run folders.

Every :class:`Experiment` is an ordinary ``nanogel`` subcommand (``preparation``,
``stretch``, ``weibull``, ``rate-sweep``, ``glsm-*``) with the documented defaults.
Nothing is tuned per experiment: the only options passed are the sample, the swept
values, the realisation counts and the horizons, listed in :func:`experiments`.

Speeds and stresses are stated in the default units reading (``bond``: d/tau_bond,
sigma/kappa_bond; docs/model.md, Units). The pulls run with the fast preset (explicit
Euler, dt = 0.02 tau, with the default's draws, prepared with RK4;
``nanogel_jax/presets.py``), the constant-stress runs with the default RK4. The quick
design is the 8x10 variant with fewer realisations; the full design is reduced where it
must be (stated in ``docs/reproduction.md``): the rate sweep runs on the 8x10 sample,
with fewer realisations at the two slowest speeds.

:func:`run_all` runs one folder per experiment under ``out``. Resumable: a finished
experiment (its ``result.json`` exists) is skipped, an interrupted one is continued with
the subcommand's ``--resume`` (its finished parts are read back). Each experiment's wall
time is written to ``timings.json`` when it ends; the report follows
(:func:`nanogel_jax.experiments.report.write_report`).
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

from .. import io
from .report import TIMINGS, write_report


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment: the ``nanogel`` ``command`` with its ``options`` (no ``--out``).

    ``options``: option name as the parsed ``args`` attribute (``max_strain``) -> value;
    a tuple repeats the option once per value, ``True`` is a bare flag.
    """

    name: str
    what: str
    command: str
    options: dict = dataclasses.field(default_factory=dict)
    resumable: bool = True  # the command takes --resume (the network scenes)

    @property
    def argv(self) -> tuple[str, ...]:
        """The command line: ``command``, then ``--option value`` per option and value."""
        words = [self.command]
        for name, value in self.options.items():
            flag = "--" + name.replace("_", "-")
            if isinstance(value, bool):
                words += [flag] if value else []
            else:
                for v in value if isinstance(value, tuple) else (value,):
                    words += [flag, str(v)]
        return tuple(words)


def _sample(rows: int, cols: int) -> dict:
    return {"rows": rows, "cols": cols}


PAIRED_P = (0.8, 1.0)  # the dual-crosslinked and the all-stable sample
SIGMA_B_P = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
RATES_FAST = (1e-2, 3e-3, 1e-3)
RATES_SLOW = (3e-4, 1e-4)
# sigma/kappa_bond (0.085 .. 0.0975 kappa)
WEIBULL_FINE_STRESS = (0.51, 0.525, 0.555, 0.57, 0.585)
QUICK_STRETCH_SEEDS = 12
QUICK_STRETCH_SPEED = 2e-3  # d/tau_bond = 3.3e-4 d/tau
PULL_MAX_STRAIN = 0.45  # rate sweeps and the quick stretch: past the healed threads
FAST = {"preset": "fast"}


def experiments(quick: bool = False) -> list[Experiment]:
    """The experiments of the full reproduction, or of its quick variant."""
    if quick:
        s = _sample(8, 10)
        return [
            Experiment("preparation", "preparation statistics, 8x10, 8 seeds", "preparation",
                       {**s, "seeds": 8, "P": PAIRED_P}),
            # 12 pairs: at 3e-4 d/tau on 8x10 the paired difference is 0.17 with a spread
            # of 0.11 per pair (docs/reproduction.md), about 5 standard errors at 12 pairs
            Experiment("stretch", f"stretch 8x10 at V = {QUICK_STRETCH_SPEED:g} d/tau_bond, "
                       f"P = 0.8 and 1.0 paired, {QUICK_STRETCH_SEEDS} seeds, fast preset",
                       "stretch", {**s, "P": PAIRED_P, "seeds": QUICK_STRETCH_SEEDS,
                                   "paired": True, "speed": QUICK_STRETCH_SPEED,
                                   "max_strain": PULL_MAX_STRAIN, **FAST}),
            Experiment("weibull", "p_b(sigma) at P = 0.8 and 1.0, 8x10, 4 seeds", "weibull",
                       {**s, "P": PAIRED_P, "seeds": 4,
                        "stress": (0.36, 0.45, 0.54, 0.63, 0.72)}),
            Experiment("rate_sweep", "fracture strain at V = 1e-2, 4e-3 d/tau_bond, 8x10, "
                       "2 seeds, fast preset", "rate-sweep",
                       {**s, "P": PAIRED_P, "seeds": 2, "speed": (1e-2, 4e-3),
                        "max_strain": PULL_MAX_STRAIN, **FAST}),
            *_glsm_experiments(),
        ]
    s = _sample(12, 15)
    r = _sample(8, 10)
    return [
        Experiment("preparation", "preparation statistics, 12x15, 8 seeds", "preparation",
                   {**s, "seeds": 8, "P": PAIRED_P}),
        Experiment("stretch", "stretch 12x15 at V = 1e-3 d/tau_bond, P = 0.8 and 1.0 "
                   "paired, 8 seeds, fast preset", "stretch",
                   {**s, "P": PAIRED_P, "seeds": 8, "paired": True, **FAST}),
        Experiment("weibull", "p_b(sigma) (10 stresses) and sigma_b(P), 12x15, 8 seeds",
                   "weibull", {**s, "P": SIGMA_B_P, "seeds": 8}),
        # on 12x15 every P broke between sigma = 0.54 and 0.60 kappa_bond: a finer grid
        # about that step, with seeds of its own, pooled with `weibull` per P in the report
        Experiment("weibull_fine", "p_b(sigma) at 5 more stresses, 0.51 .. 0.585 "
                   "kappa_bond, 12x15, 8 seeds", "weibull",
                   {**s, "P": SIGMA_B_P, "seeds": 8, "seed0": 5000,
                    "stress": WEIBULL_FINE_STRESS}),
        Experiment("rate_sweep", "fracture strain, V = 1e-2 .. 1e-3 d/tau_bond, 8x10, "
                   "4 seeds, fast preset", "rate-sweep",
                   {**r, "P": PAIRED_P, "seeds": 4, "speed": RATES_FAST,
                    "max_strain": PULL_MAX_STRAIN, **FAST}),
        Experiment("rate_sweep_slow", "fracture strain, V = 3e-4, 1e-4 d/tau_bond, 8x10, "
                   "2 seeds, fast preset", "rate-sweep",
                   {**r, "P": PAIRED_P, "seeds": 2, "seed0": 1000, "speed": RATES_SLOW,
                    "max_strain": PULL_MAX_STRAIN, **FAST}),
        *_glsm_experiments(),
        *_calibration_experiments(),
        *_sensitivity_experiments(),
    ]


CALIBRATION_KT = (1.5e-4, 2.0e-4, 2.5e-4, 2.8e-4, 3.1e-4, 3.5e-4, 4.0e-4)


def _calibration_experiments() -> list[Experiment]:
    """Preparation of the 8x10 sample over kT: the lower edge of the usable window."""
    return [Experiment(f"calibration_kT{kT:g}", f"preparation at kT = {kT:g}, 8x10, 8 seeds",
                       "preparation", {**_sample(8, 10), "seeds": 8, "P": 0.8, "kT": kT})
            for kT in CALIBRATION_KT]


# Open points of docs/model.md, each flipped alone from the defaults (docs/reproduction.md).
SENSITIVITY = {
    "default": {},
    "valence_counts_intra": {"valence_counts_intra": True},
    "pick_order_random": {"pick_order": "random"},
    "scheme_published": {"scheme": "published"},
    "excluded_volume": {"excluded_volume": True},
    "kT_2.5e-4": {"kT": 2.5e-4},
    "kT_3.1e-4": {"kT": 3.1e-4},
}


def _sensitivity_experiments() -> list[Experiment]:
    """A short paired stretch of the 5x10 sample for each open-point variant."""
    return [Experiment(f"sensitivity_{name}", f"stretch 5x10, {name.replace('_', ' ')}, "
                       "4 paired seeds, fast preset", "stretch",
                       {**_sample(5, 10), "P": PAIRED_P, "seeds": 4, "paired": True, **FAST,
                        **flipped})
            for name, flipped in SENSITIVITY.items()]


def _glsm_experiments() -> list[Experiment]:
    return [
        Experiment(f"glsm_{cmd.split('-')[1]}_{mode}", f"gLSM {cmd.split('-')[1]}, {mode}",
                   cmd, {"mode": mode}, resumable=False)
        for cmd in ("glsm-creep", "glsm-hexagon", "glsm-relax") for mode in ("shear", "bulk")
    ]


def _run_one(exp: Experiment, folder: Path, progress: bool) -> float:
    """Run (or continue) one experiment into ``folder``; returns its wall time in s."""
    from .. import cli

    argv = [*exp.argv, "--out", str(folder)]
    if exp.resumable:
        if not progress:
            argv.append("--no-progress")
        if (folder / io.MANIFEST).exists():
            argv.append("--resume")
    elif folder.exists():  # the gLSM scenes take seconds: start them again
        shutil.rmtree(folder)
    t0 = time.perf_counter()
    code = cli.main(argv)
    if code:
        raise RuntimeError(f"experiment {exp.name} failed (nanogel {' '.join(argv)}: exit {code})")
    return time.perf_counter() - t0


def run_all(out: Path, quick: bool, only: list[str] | None = None, progress: bool = True):
    """Run every experiment not yet finished in ``out``; then write the report."""
    exps = experiments(quick)
    names = [e.name for e in exps]
    for n in only or []:
        if n not in names:
            raise ValueError(f"--only: unknown experiment {n!r}; choose from {names}")
    out.mkdir(parents=True, exist_ok=True)
    timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
    for exp in exps:
        if only and exp.name not in only:
            continue
        folder = out / exp.name
        if (folder / io.RESULT).exists():
            print(f"[reproduce] {exp.name}: done ({timings.get(exp.name, {}).get('wall_s', '?')}"
                  " s), skipped")
            continue
        print(f"[reproduce] {exp.name}: {exp.what}", flush=True)
        resumed = (folder / io.MANIFEST).exists()
        wall = _run_one(exp, folder, progress)
        # read again: another `nanogel reproduce --only ...` may share the folder
        timings = io.read_json(out / TIMINGS) if (out / TIMINGS).exists() else {}
        timings[exp.name] = {"what": exp.what, "argv": list(exp.argv),
                             "wall_s": round(wall, 1), "resumed": resumed}
        io.write_json(out / TIMINGS, timings)
    return write_report(out, exps, quick)
