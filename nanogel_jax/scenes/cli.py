"""``nanogel`` subcommands of the network scenes: ``stretch``, ``creep``, ``weibull``,
``rate-sweep``.

Each writes a run folder (``--out``, default ``runs/<command>``): ``run.json`` (the
command and its options), ``parts/*.npz`` (every finished batch of realisations, written
as it completes, so ``--resume`` loses nothing), ``result.json`` (parameters, versions,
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

import numpy as np

from .. import io, units
from ..cli_core import add_model_options, model_and_params, vars_for_manifest
from .samples import N_EQUILIBRATE_HELP, Samples, from_option, identical_groups, independence_note

# Defaults are stated in the reading of --units, by default "bond" (docs/model.md, Units:
# V in d/tau_bond, sigma/kappa_bond; tau_bond = 6 tau, kappa_bond = kappa/6).
DEFAULT_UNITS = "bond"
# Pulling speed of `nanogel stretch`: the publication's, 1e-3 d/tau_bond (1.67e-4 d/tau).
DEFAULT_SPEED = 1e-3
# Applied stresses (sigma/kappa_bond) of `nanogel creep` / `weibull`: 0.05 .. 0.14 kappa; a
# probe of the 8x10 sample (P = 0.8, horizon 1e4 steps) broke none of 2 at 0.07 kappa and
# both at 0.10 kappa (docs/scenes.md).
DEFAULT_STRESSES = (0.30, 0.36, 0.42, 0.48, 0.54, 0.60, 0.66, 0.72, 0.78, 0.84)
# Speeds of `nanogel rate-sweep`: the publication's range, 1e-4 .. 1e-2 d/tau_bond.
DEFAULT_RATES = (1e-4, 3e-4, 1e-3, 3e-3, 1e-2)


def _values(v, default):
    return list(v) if v else list(default)


def _check_params(params, **sweeps):
    """Validate ``params`` with every swept value (ValueError names the field and range)."""
    from ..params import validate

    for name, values in sweeps.items():
        if len(set(values)) != len(values):
            raise ValueError(f"--{name} values must be distinct, got {values}")
        for v in values:
            validate(params.replace(**{name: v}))


def _units_record(args, params) -> dict:
    """The reading of ``--units`` for ``result.json``: name, labels, factors to the model;
    and the integrator preset of a pull where it is not the default."""
    from ..presets import FAST_VALIDATION

    record = {"units": args.units, "unit_labels": units.labels(args.units),
              "unit_factors_to_model": units.factors(args.units, params)}
    if getattr(args, "preset", "default") == "fast":
        record["preset"] = {"name": "fast", "validation": FAST_VALIDATION}
    return record


class _Notes:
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


def _progress_bar(args, total, desc):
    if not args.progress:
        return False
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", desc=desc)


# --- stretch ---------------------------------------------------------------------------


def _stretch_config(args):
    """The :class:`Stretch` of the options; its refusals name the options."""
    from .stretch import Stretch

    try:
        return Stretch(max_strain=args.max_strain, record_strain=args.record_strain,
                       confirm_strain=args.confirm_strain)
    except ValueError as exc:
        message = str(exc)
        for name in ("max_strain", "record_strain", "confirm_strain"):
            message = message.replace(name, "--" + name.replace("_", "-"))
        raise ValueError(message) from None


def _stretch(args) -> int:
    from .. import plotting, trajectory
    from ..model import member
    from . import plots
    from .stretch import pull_warnings, run_stretch, summarise, summary_in_units

    model, params = model_and_params(args, loading="velocity")
    Ps = _values(args.P, [params.P])
    samples = Samples(args, model, Ps)
    _check_params(params, P=Ps)
    if not params.speed > 0:
        raise ValueError(f"--speed must be > 0 for a stretch, got {params.speed}")
    if args.trajectory:
        _check_writer(args.trajectory_format)
    speed = params.speed  # in the reading of --units
    params = params.replace(speed=units.speed_to_model(speed, args.units, params))
    label = units.labels(args.units)
    config = _stretch_config(args)
    folder = io.open_run_folder(args.out or "runs/stretch", "stretch", vars_for_manifest(args),
                                resume=args.resume, overwrite=args.overwrite)
    print(samples.describe(model))
    total = len(Ps) * config.max_steps(model, float(params.speed), float(params.dt))
    bar = _progress_bar(args, total, "stretch")
    summaries, seeds_of, notes = {}, {}, _Notes()
    for k, P in enumerate(Ps):
        # --paired: every P prepares the same realisations (same bonds and notch; the
        # stable/labile draw is shared too), so P values compare pair by pair.
        seeds = samples.seeds(0 if args.paired else k)
        seeds_of[P] = seeds
        p = params.replace(P=P)

        def compute(p=p, seeds=seeds, P=P):
            state = samples.batch(model, p, seeds)
            before = member(state, 0)
            _, rec, snaps = run_stretch(model, state, p, config, progress=bar)
            rec["prepared_as"] = identical_groups(state)
            _stretch_snapshots(model, rec, snaps, before, folder / f"snapshots_P{P:g}.png",
                               seeds[0])
            frames, info = _frames(rec, snaps, before, seeds[0])
            if args.trajectory:
                trajectory.write(folder / f"trajectory_P{P:g}.{args.trajectory_format}",
                                 frames, info)
            if args.movie:
                plotting.movie(model, frames, [f"P = {P:g}, seed {seeds[0]}: strain "
                                               f"{i['strain']:.3f}" for i in info],
                               folder / f"movie_P{P:g}.gif")
            return rec

        arrays, resumed = io.sweep_part(folder, f"P{P:g}", compute)
        if resumed and bar:
            bar.update(config.max_steps(model, float(params.speed), float(params.dt)))
        summaries[P] = summary_in_units(summarise(arrays), args.units, params)
        notes.add(f"P = {P:g}", arrays, seeds)
    if bar:
        bar.close()
    warned = {P: pull_warnings(s) for P, s in summaries.items()}
    result = {
        "command": "stretch", "versions": io.versions(), "params": params.to_dict(),
        "preparation": samples.preparation(model),
        **_units_record(args, params), "P": Ps,
        "seeds": {f"{P:g}": seeds_of[P] for P in Ps}, "paired": args.paired,
        "stress_normalisation": "x-force of the network on the fixed right-edge nodes "
                                f"(tension positive) / undeformed height H0, units "
                                f"{label['stress']}",
        "N_labile_max": "floor(N_perimeter * inter_valence / 2) - N_stable",
        "fracture_strain_definition": "first strain from which the left edge stays "
                                      "disconnected from the right edge (the load-bearing "
                                      "stress is zero for good), confirmed over "
                                      f"{config.confirm_strain} strain; null: not fractured "
                                      "by max_strain",
        "speed": float(speed), "record_every_steps": config.record_every(
            model, float(params.speed), float(params.dt)),
        "per_P": {f"{P:g}": _jsonable_summary(s) for P, s in summaries.items()},
        "warnings": {f"{P:g}": w for P, w in warned.items() if w},
        **notes.record(),
    }
    io.write_json(folder / io.RESULT, result)
    io.write_npz(folder / "result.npz", **{f"P{P:g}_{k}": v for P, s in summaries.items()
                                           for k, v in s.items()})
    fig = plots.stretch_figure(summaries, units=args.units, title=f"{model.topology.rows}x"
                               f"{model.topology.cols}, V = {float(speed):g} "
                               f"{label['speed']}, {args.seeds} seeds per P")
    plots.save(fig, folder / "stretch.png")
    for P, s in summaries.items():
        print(f"P = {P:g}: fracture strain {s['fracture_strain_mean']:.4f} +- "
              f"{s['fracture_strain_sem']:.4f} (sem; {s['n_fractured']}/{args.seeds} "
              f"fractured); peak stress {np.mean(s['peak_stress']):.4g}, drag at peak "
              f"{np.mean(s['drag_at_peak']):.3g} ({label['stress']})")
    for P, found in result["warnings"].items():
        for w in found:
            print(f"warning (P = {P}): {w}")
    notes.show()
    print(f"wrote {folder / io.RESULT}, {folder / 'stretch.png'}")
    return 0


def _stretch_snapshots(model, rec, snaps, before, path, seed):
    """Member 0 before the pull, at the chunk end nearest the stress peak, and at the end."""
    from . import plots

    i_peak = int(np.argmax(rec["stress"][0]))
    during = min(snaps, key=lambda s: abs(s[0] - 1 - i_peak))
    after = snaps[-1]
    strain = rec["strain"][0]
    fig = plots.snapshots_figure(model, [before, during[1], after[1]], [
        f"seed {seed}: before the pull",
        f"near the stress peak, strain {strain[during[0] - 1]:.3f}",
        f"end, strain {strain[after[0] - 1]:.3f}"])
    plots.save(fig, path)


def _frames(rec, snaps, before, seed):
    """Member 0 before the pull and at every chunk end, with the frames' strain and seed."""
    strain = rec["strain"][0]
    return ([before] + [s for _, s in snaps],
            [{"strain": 0.0, "seed": seed}] + [{"strain": float(strain[n - 1]), "seed": seed}
                                               for n, _ in snaps])


def _check_writer(fmt: str) -> None:
    """Refuse --trajectory in a format whose writer is not installed."""
    package = {"extxyz": "ase", "gsd": "gsd"}[fmt]
    try:
        __import__(package)
    except ImportError:
        raise ValueError(f"--trajectory-format {fmt} writes with {package}, which is not "
                         "installed: pip install 'nanogel_jax[files]'") from None


def _jsonable_summary(s: dict) -> dict:
    return {k: (np.asarray(v).tolist() if np.ndim(v) else v) for k, v in s.items()}


# --- creep and weibull -----------------------------------------------------------------


def _creep(args) -> int:
    return _constant_stress(args, fit=False)


def _weibull(args) -> int:
    return _constant_stress(args, fit=True)


def _constant_stress(args, fit: bool) -> int:
    from ..analysis import weibull
    from . import plots
    from .creep import Creep, run_creep

    model, params = model_and_params(args, loading="stress")
    Ps = _values(args.P, [params.P])
    sigmas = _values(args.stress, DEFAULT_STRESSES)  # in the reading of --units
    model_sigmas = [units.stress_to_model(s, args.units, params) for s in sigmas]
    params = params.replace(stress=units.stress_to_model(params.stress, args.units, params))
    label = units.labels(args.units)
    samples = Samples(args, model, Ps)
    _check_params(params, P=Ps, stress=model_sigmas)
    if any(s <= 0 for s in sigmas):
        raise ValueError(f"--stress values must be > 0, got {sigmas}")
    config = Creep(horizon=args.horizon, check_every=args.check_every)
    folder = io.open_run_folder(args.out or f"runs/{args.command}", args.command,
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    print(samples.describe(model))
    bar = _progress_bar(args, len(Ps) * len(sigmas) * config.horizon, args.command)
    per_P, seeds_of, notes = {}, {}, _Notes()
    for k, P in enumerate(Ps):
        broke, times = [], []
        for i, (sigma, sigma_model) in enumerate(zip(sigmas, model_sigmas)):
            seeds = samples.seeds(k * len(sigmas) + i)
            seeds_of[f"{P:g}/{sigma:g}"] = seeds
            p = params.replace(P=P, stress=sigma_model)

            def compute(p=p, seeds=seeds):
                state = samples.batch(model, p, seeds)
                return {**run_creep(model, state, p, config, progress=bar),
                        "prepared_as": identical_groups(state)}

            arrays, resumed = io.sweep_part(folder, f"P{P:g}_sigma{sigma:g}", compute)
            if resumed and bar:
                bar.update(config.horizon)
            notes.add(f"P = {P:g}, sigma = {sigma:g}", arrays, seeds)
            broke.append(arrays["broken"])
            times.append(units.time_from_model(arrays["fracture_time"], args.units, params))
        broke, times = np.asarray(broke), np.asarray(times)
        entry = {"sigma": sigmas, "n": args.seeds, "n_broken": broke.sum(axis=1),
                 "p_break": broke.mean(axis=1), "fracture_time": times}
        if fit:
            # fitted on the stated stresses: p_b depends on sigma / sigma_b only, so
            # sigma_b (with its interval and notes) comes out in the reading of --units
            entry["least_squares"] = weibull.fit_least_squares(sigmas, entry["p_break"])
            entry["maximum_likelihood"] = weibull.fit_maximum_likelihood(
                sigmas, entry["n_broken"], args.seeds)
        per_P[P] = entry
    if bar:
        bar.close()
    result = {
        "command": args.command, "versions": io.versions(), "params": params.to_dict(),
        "preparation": samples.preparation(model),
        **_units_record(args, params), "P": Ps, "sigma": sigmas, "seeds": seeds_of,
        "horizon_steps": config.horizon,
        "check_every_steps": config.check_every,
        "stress_normalisation": "applied total force per edge / undeformed height H0, "
                                f"units {label['stress']}",
        "fracture_time_units": f"{label['time']} (first check at which no bonded path joins "
                               "the edges; null: not broken within the horizon)",
        "per_P": {f"{P:g}": e for P, e in per_P.items()},
        **notes.record(),
    }
    if fit:
        ml = [per_P[P]["maximum_likelihood"] for P in Ps]
        result["sigma_b_of_P"] = {
            "P": Ps, "sigma_b": [m["sigma_b"] for m in ml],
            "sigma_b_ci95": [m["sigma_b_ci95"] for m in ml],
            "m": [m["m"] for m in ml], "m_ci95": [m["m_ci95"] for m in ml]}
    io.write_json(folder / io.RESULT, result)
    io.write_npz(folder / "result.npz", sigma=np.asarray(sigmas), P=np.asarray(Ps),
                 **{f"P{P:g}_{k}": np.asarray(e[k]) for P, e in per_P.items()
                    for k in ("n_broken", "p_break", "fracture_time")})
    for P, e in per_P.items():
        print(f"P = {P:g}: p_break {np.round(e['p_break'], 3).tolist()} at sigma {sigmas} "
              f"({label['stress']})")
        if fit:
            for name in ("least_squares", "maximum_likelihood"):
                f = e[name]
                print(f"  {name}: sigma_b = {f['sigma_b']:.4g} {f['sigma_b_ci95']}, "
                      f"m = {f['m']:.3g} {f['m_ci95']}" + (f"  ({f['note']})" if f.get("note")
                                                            else ""))
    notes.show()
    if fit:
        plots.save(plots.weibull_figure(per_P, units=args.units, title=f"{model.topology.rows}"
                                        f"x{model.topology.cols}, horizon {config.horizon} "
                                        "steps"), folder / "weibull.png")
        if len(Ps) > 1:
            sb = result["sigma_b_of_P"]
            ci = np.asarray([c if c is not None else [np.nan, np.nan]
                             for c in sb["sigma_b_ci95"]], float)
            plots.save(plots.sigma_b_figure(Ps, sb["sigma_b"], ci[:, 0], ci[:, 1], args.units),
                       folder / "sigma_b_of_P.png")
    print(f"wrote {folder / io.RESULT}")
    return 0


# --- rate sweep ------------------------------------------------------------------------


def _rate_sweep(args) -> int:
    import jax.numpy as jnp

    from . import plots
    from .rate_sweep import run_rate

    model, params = model_and_params(args, loading="velocity")
    Ps = _values(args.P, [0.8, 1.0])
    rates = _values(args.speed, DEFAULT_RATES)  # in the reading of --units
    model_rates = [units.speed_to_model(v, args.units, params) for v in rates]
    params = params.replace(speed=units.speed_to_model(params.speed, args.units, params))
    samples = Samples(args, model, Ps)
    _check_params(params, P=Ps, speed=model_rates)
    if any(v <= 0 for v in rates):
        raise ValueError(f"--speed values must be > 0, got {rates}")
    config = _stretch_config(args)
    folder = io.open_run_folder(args.out or "runs/rate-sweep", "rate-sweep",
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    print(samples.describe(model))
    total = sum(config.max_steps(model, v, float(params.dt)) for v in model_rates)
    bar = _progress_bar(args, total, "rate-sweep")
    eps = {P: [] for P in Ps}
    seeds, notes, warnings = {}, _Notes(), {}
    for i, (V, V_model) in enumerate(zip(rates, model_rates)):
        # one batch per speed (one horizon): every P and seed together
        member_P = [P for P in Ps for _ in samples.offsets]
        member_seed = [s for k in range(len(Ps)) for s in samples.seeds(i * len(Ps) + k)]
        seeds[f"{V:g}"] = member_seed
        p = params.replace(speed=V_model, P=jnp.asarray(member_P, jnp.result_type(float)))

        def compute(p=p, member_seed=member_seed):
            state = samples.batch(model, p, member_seed)
            return {**run_rate(model, state, p, config, progress=bar),
                    "prepared_as": identical_groups(state)}

        arrays, resumed = io.sweep_part(folder, f"V{V:g}", compute)
        if resumed and bar:
            bar.update(config.max_steps(model, V_model, float(params.dt)))
        notes.add(f"V = {V:g}", arrays, member_seed)
        e = arrays["fracture_strain"].reshape(len(Ps), len(samples.offsets))
        peak = arrays["peak_stress"].reshape(e.shape)
        for k, P in enumerate(Ps):
            eps[P].append(e[k])
            if not np.any(peak[k] > 0):
                warnings[f"V = {V:g}, P = {P:g}"] = (
                    "the fixed-edge stress never becomes positive: no realisation is pulled "
                    "into tension before it fails (drag-dominated: its fracture strain "
                    "measures the pull, not the material)")
    if bar:
        bar.close()
    curves = {}
    for P in Ps:
        e = np.asarray(eps[P], float)  # (n_rates, seeds)
        ok = np.isfinite(e)
        n = ok.sum(axis=1)
        mean = np.array([np.mean(r[f]) if f.any() else np.nan for r, f in zip(e, ok)])
        std = np.array([np.std(r[f], ddof=1) if f.sum() > 1 else np.nan for r, f in zip(e, ok)])
        curves[P] = {"rate": rates, "fracture_strain": e, "n_fractured": n,
                     "fracture_strain_mean": mean, "fracture_strain_std": std}
    io.write_json(folder / io.RESULT, {
        **notes.record(),
        "command": "rate-sweep", "versions": io.versions(), "params": params.to_dict(),
        "preparation": samples.preparation(model),
        **_units_record(args, params), "P": Ps, "rate": rates,
        "rate_units": f"{units.labels(args.units)['speed']} (d = 2 Delta)", "seeds": seeds,
        "fracture_strain_definition": "first strain from which the edges stay disconnected "
                                      "(confirmed over confirm_strain; null: not fractured "
                                      "by max_strain)",
        "per_P": {f"{P:g}": c for P, c in curves.items()},
        "warnings": warnings,
    })
    io.write_npz(folder / "result.npz", rate=np.asarray(rates),
                 **{f"P{P:g}_fracture_strain": c["fracture_strain"] for P, c in curves.items()})
    plots.save(plots.rate_figure(curves, end_strain=config.max_strain, units=args.units),
               folder / "fracture_strain_of_rate.png")
    for P, c in curves.items():
        print(f"P = {P:g}: eps_b {np.round(c['fracture_strain_mean'], 4).tolist()} at V {rates} "
              f"({units.labels(args.units)['speed']})")
    for point, w in warnings.items():
        print(f"warning ({point}): {w}")
    notes.show()
    print(f"wrote {folder / io.RESULT}")
    return 0


# --- parser ----------------------------------------------------------------------------


def _units_option(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("units")
    g.add_argument("--units", choices=units.UNITS, default=DEFAULT_UNITS,
                   help="reading of the stated and reported speeds, stresses and times "
                   "(--speed, --stress, results): bond = the publication's kappa is the "
                   "inter-unit bond stiffness kappa_inter (tau_bond = (kappa/kappa_inter) "
                   "tau, sigma/kappa_bond, V in d/tau_bond); intra = kappa is the "
                   "intra-unit stiffness (tau = 1/(mu kappa), sigma/kappa, V in d/tau); "
                   "the model parameters (--dt, --kappa, --kT, ...) stay in the model's "
                   "units (docs/model.md, Units)")


def _common(p: argparse.ArgumentParser, sweep: tuple[str, ...], seeds: int,
            sweep_defaults: dict[str, str] | None = None, preset: bool = False,
            start_from: bool = True) -> None:
    add_model_options(p, sweep=sweep, sweep_defaults=sweep_defaults, preset=preset)
    g = p.add_argument_group("realisations and run folder")
    g.add_argument("--seeds", type=int, default=seeds,
                   help="independent realisations per point (own preparation and notch)")
    g.add_argument("--seed0", type=int, default=0, help="first seed")
    g.add_argument("--n-equilibrate", type=int, default=None, help=N_EQUILIBRATE_HELP)
    g.add_argument("--notch", choices=("auto", "on", "off"), default="auto",
                   help="notch the bottom row (auto: samples of more than 50 units)")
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


def _stretch_options(p: argparse.ArgumentParser) -> None:
    from ..presets import FAST_VALIDATION, PRESETS
    from .stretch import Stretch

    d = Stretch()
    g = p.add_argument_group("stretch")
    g.add_argument("--max-strain", type=float, default=d.max_strain,
                   help="end of the pull if not all have fractured")
    g.add_argument("--record-strain", type=float, default=d.record_strain,
                   help="strain between records")
    g.add_argument("--confirm-strain", type=float, default=d.confirm_strain,
                   help="strain over which a sample must stay disconnected for its fracture "
                   "to count")
    g.add_argument("--preset", choices=sorted(PRESETS), default="default",
                   help="integrator of the pull: default = RK4, dt = 0.01 tau; fast = "
                   "explicit Euler, dt = 0.04 tau (about 16x fewer force evaluations); "
                   "both prepare the sample with the default. Validation: "
                   + FAST_VALIDATION.replace("%", "%%"))


def register(sub) -> None:
    from ..cli import Formatter, command_help
    from .creep import Creep

    p = sub.add_parser("stretch", formatter_class=Formatter, help=command_help("stretch"))
    _common(p, sweep=("P",), seeds=8, preset=True)
    _units_option(p)
    _stretch_options(p)
    p.add_argument("--paired", action="store_true",
                   help="the same seeds for every P (paired comparison over realisations)")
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
    p.set_defaults(func=_stretch, speed=DEFAULT_SPEED)

    d = Creep()
    for name, func in (("creep", _creep), ("weibull", _weibull)):
        p = sub.add_parser(name, formatter_class=Formatter, help=command_help(name))
        _common(p, sweep=("P", "stress"), seeds=8,
                sweep_defaults={"stress": f"{list(DEFAULT_STRESSES)}, see the description"})
        _units_option(p)
        g = p.add_argument_group("constant stress")
        g.add_argument("--horizon", type=int, default=d.horizon,
                       help="steps under load per realisation")
        g.add_argument("--check-every", type=int, default=d.check_every,
                       help="steps between fracture checks")
        p.set_defaults(func=func)
        p.description = (f"stress values default to {list(DEFAULT_STRESSES)} (sigma = "
                         "applied edge force / H0, units kappa_bond, or kappa with --units "
                         "intra)")

    p = sub.add_parser("rate-sweep", formatter_class=Formatter,
                       help=command_help("rate-sweep"))
    _common(p, sweep=("P", "speed"), seeds=4, preset=True,
            sweep_defaults={"P": "[0.8, 1.0]",
                            "speed": f"{list(DEFAULT_RATES)}, see the description"})
    _units_option(p)
    _stretch_options(p)
    p.set_defaults(func=_rate_sweep)
    p.description = (f"speeds default to {list(DEFAULT_RATES)} d/tau_bond (d/tau with --units "
                     "intra), P to [0.8, 1.0]; one batch (one horizon) per speed")
