"""``nanogel creep`` and ``nanogel weibull``: constant stress over a horizon for every P
and stress, p_b(sigma), fracture times, and (weibull) the fits and sigma_b(P)
(:mod:`nanogel_jax.scenes.creep`, :mod:`nanogel_jax.analysis.weibull`)."""

from __future__ import annotations

import numpy as np

from .. import io, units
from ..cli_core import model_and_params, vars_for_manifest
from .cli import (
    DEFAULT_STRESSES,
    Notes,
    check_params,
    fitted_batch,
    progress_bar,
    sweep_values,
    units_record,
)
from .samples import Samples, groups_of, network_digests


def creep_command(args) -> int:
    return _constant_stress(args, fit=False)


def weibull_command(args) -> int:
    return _constant_stress(args, fit=True)


def _constant_stress(args, fit: bool) -> int:
    from .. import plotting
    from ..analysis import weibull
    from .creep import creep_config, creep_sweep

    model, params = model_and_params(args, loading="stress")
    Ps = sweep_values(args.P, [params.P])
    sigmas = sweep_values(args.stress, DEFAULT_STRESSES)  # in the reading of --units
    model_sigmas = [units.stress_to_model(s, args.units, params) for s in sigmas]
    params = params.replace(stress=units.stress_to_model(params.stress, args.units, params))
    label = units.labels(args.units)
    samples = Samples(args, model, Ps)
    check_params(params, P=Ps, stress=model_sigmas)
    if args.batch_size < 1:
        raise ValueError(f"--batch-size must be >= 1, got {args.batch_size}")
    if any(s <= 0 for s in sigmas):
        raise ValueError(f"--stress values must be > 0, got {sigmas}")
    config = creep_config(args.preset, args.horizon, args.check_every)
    # as many rows as --batch-size, the members and the memory budget allow
    batch_size = fitted_batch(args, model, min(args.batch_size,
                                               len(Ps) * len(sigmas) * args.seeds))
    # the manifest records the steps the run holds (the preset's defaults as numbers)
    args.horizon, args.check_every = config.horizon, config.check_every
    folder = io.open_run_folder(args.out or f"runs/{args.command}", args.command,
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    print(samples.describe(model))
    # every (P, stress, seed) is one member; all of them go through one batch
    points = [(P, sigma, sigma_model) for P in Ps
              for sigma, sigma_model in zip(sigmas, model_sigmas, strict=True)]
    seeds_of = {f"{P:g}/{sigma:g}": samples.seeds(n) for n, (P, sigma, _) in enumerate(points)}
    seeds = np.concatenate(list(seeds_of.values()))
    point = np.repeat(np.arange(len(points)), args.seeds)
    values = {"P": np.asarray([points[n][0] for n in point], float),
              "stress": np.asarray([points[n][2] for n in point], float)}
    bar = progress_bar(args, len(seeds) * config.horizon, args.command)
    arrays = creep_sweep(model, params, values, lambda rows, p: samples.batch(
        model, p, seeds[rows], rows % args.seeds), network_digests, config,
        batch_size=batch_size, out=folder, progress=bar)
    per_P, notes = {}, Notes()
    for k, P in enumerate(Ps):
        broke, times = [], []
        for i, sigma in enumerate(sigmas):
            rows = np.flatnonzero(point == k * len(sigmas) + i)
            notes.add(f"P = {P:g}, sigma = {sigma:g}",
                      {"prepared_as": groups_of(arrays["digest"][rows])},
                      seeds_of[f"{P:g}/{sigma:g}"])
            broke.append(arrays["broken"][rows])
            times.append(units.time_from_model(arrays["fracture_time"][rows], args.units,
                                               params))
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
        **units_record(args, params), "P": Ps, "sigma": sigmas, "seeds": seeds_of,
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
        title = (f"{model.topology.rows}x{model.topology.cols}, horizon {config.horizon} "
                 "steps")
        plotting.save(plotting.weibull_figure(per_P, units=args.units, title=title),
                      folder / "weibull.png")
        if len(Ps) > 1:
            sb = result["sigma_b_of_P"]
            ci = np.asarray([c if c is not None else [np.nan, np.nan]
                             for c in sb["sigma_b_ci95"]], float)
            plotting.save(plotting.sigma_b_figure(Ps, sb["sigma_b"], ci[:, 0], ci[:, 1],
                                                  args.units), folder / "sigma_b_of_P.png")
    print(f"wrote {folder / io.RESULT}")
    return 0
