"""``nanogel rate-sweep``: fracture strain against pulling speed for several P, one batch
of every P and seed per speed (:mod:`nanogel_jax.scenes.rate_sweep`)."""

from __future__ import annotations

import numpy as np

from .. import io, units
from ..analysis import statistics
from ..cli_core import model_and_params, vars_for_manifest
from .cli import (
    DEFAULT_RATES,
    Notes,
    check_distinct,
    check_params,
    fitted_batch,
    progress_bar,
    stretch_config,
    sweep_point,
    sweep_values,
    units_record,
)
from .samples import Samples


def rate_sweep_command(args) -> int:
    import jax.numpy as jnp

    from .. import plotting
    from .rate_sweep import run_rate

    model, params = model_and_params(args, loading="velocity")
    Ps = sweep_values(args.P, [0.8, 1.0])
    rates = sweep_values(args.speed, DEFAULT_RATES)  # in the reading of --units
    check_distinct("speed", rates)
    configs = [stretch_config(args, V) for V in rates]  # one pull (one horizon) per speed
    samples = Samples(args, model, Ps)
    check_params(params, P=Ps)
    n = len(Ps) * len(samples.offsets)
    fitted_batch(args, model, n, together=(n, "of a speed (--P x --seeds)",
                                           "lower --seeds, run fewer --P at a time"))
    folder = io.open_run_folder(args.out or "runs/rate-sweep", "rate-sweep",
                                vars_for_manifest(args), resume=args.resume,
                                overwrite=args.overwrite)
    print(samples.describe(model))
    total = sum(c.max_steps(model, params) for c in configs)
    bar = progress_bar(args, total, "rate-sweep")
    eps = {P: [] for P in Ps}
    seeds, notes, warnings = {}, Notes(), {}
    for i, (V, config_V) in enumerate(zip(rates, configs, strict=True)):
        # one batch per speed (one horizon): every P and seed together
        member_P = [P for P in Ps for _ in samples.offsets]
        member_seed = [s for k in range(len(Ps)) for s in samples.seeds(i * len(Ps) + k)]
        seeds[f"{V:g}"] = member_seed
        p = params.replace(P=jnp.asarray(member_P, jnp.result_type(float)))

        def pull(state, p=p, config_V=config_V):
            return run_rate(model, state, p, config_V, progress=bar)

        arrays = sweep_point(folder, f"V{V:g}", samples, model, p, member_seed, pull, bar,
                             config_V.max_steps(model, params))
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
        mean, std, n = np.array([statistics.mean_sd(r) for r in e]).T
        n = n.astype(int)
        curves[P] = {"rate": rates, "fracture_strain": e, "n_fractured": n,
                     "fracture_strain_mean": mean, "fracture_strain_std": std}
    io.write_json(folder / io.RESULT, {
        **notes.record(),
        "command": "rate-sweep", "versions": io.versions(), "params": params.to_dict(),
        "preparation": samples.preparation(model),
        **units_record(args, params), "P": Ps, "rate": rates,
        "rate_units": f"{units.labels(args.units)['speed']} (d = 2 Delta)", "seeds": seeds,
        "fracture_strain_definition": "first strain from which the edges stay disconnected "
                                      "(confirmed over confirm_strain; null: not fractured "
                                      "by max_strain)",
        "per_P": {f"{P:g}": c for P, c in curves.items()},
        "warnings": warnings,
    })
    io.write_npz(folder / "result.npz", rate=np.asarray(rates),
                 **{f"P{P:g}_fracture_strain": c["fracture_strain"] for P, c in curves.items()})
    plotting.save(plotting.rate_figure(curves, end_strain=configs[0].max_strain, units=args.units),
               folder / "fracture_strain_of_rate.png")
    for P, c in curves.items():
        print(f"P = {P:g}: eps_b {np.round(c['fracture_strain_mean'], 4).tolist()} at V {rates} "
              f"({units.labels(args.units)['speed']})")
    for point, w in warnings.items():
        print(f"warning ({point}): {w}")
    notes.show()
    print(f"wrote {folder / io.RESULT}")
    return 0
