"""``nanogel tune``: recover spring parameters from a stress-strain curve with optax.

The target is either a recorded curve (``--target file.npy``: one stress per record) or
synthesised from known parameters (``--truth kappa_inter=0.1667``), in which case the
start is perturbed by ``--perturb`` (a fraction) so the fit has something to recover.
The sample's bonds are frozen (kinetics off) and relaxed from the lattice before the
pull, so the fit is deterministic (pathwise gradients). Writes ``result.json`` (every
iteration: loss, gradient norm, values) and ``fit.png`` (loss and curves).
"""

from __future__ import annotations

import os

import numpy as np

from .. import io
from ..cli_core import add_model_options, add_out_option, model_and_params, vars_for_manifest


def _pairs(items):
    out = {}
    for item in items or []:
        name, _, value = item.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--truth expects NAME=VALUE, got {item!r}") from None
    return out


def _read_target(path: str, n_records: int) -> np.ndarray:
    """The target stress curve of ``--target``: ``.npy`` or text, one finite value per
    record (``ValueError`` naming the file otherwise)."""
    if not os.path.isfile(path):
        raise ValueError(f"--target {path}: no such file")
    try:
        target = np.load(path) if path.endswith(".npy") else np.loadtxt(path)
        target = np.asarray(target, float).reshape(-1)
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"--target {path} cannot be read as a .npy or text file of "
                         f"numbers ({exc})") from None
    if target.shape != (n_records,) or not np.all(np.isfinite(target)):
        raise ValueError(f"--target {path} must hold {n_records} finite stresses (one per "
                         f"record: --steps / --record-every), got {target.size} values"
                         + ("" if np.all(np.isfinite(target)) else ", some not finite"))
    return target


def _tune(args) -> int:
    import jax.numpy as jnp

    from ..model import init_state
    from ..params import validate
    from ..simulate import run
    from . import estimators, tune

    model, params = model_and_params(args)
    fit_names = estimators.check_wrt(args.fit or ("kappa_inter", "mobility"), "pathwise", model)
    if args.relax_steps < 0 or args.steps < 1 or args.record_every < 1:
        raise ValueError("--steps and --record-every must be >= 1 and --relax-steps >= 0")
    if (args.target is None) == (not args.truth):
        raise ValueError("give exactly one of --target FILE and --truth NAME=VALUE")
    validate(params)
    if args.steps % args.record_every:
        raise ValueError(f"--steps ({args.steps}) must be a multiple of --record-every "
                         f"({args.record_every})")
    if args.target is not None:
        target = _read_target(args.target, args.steps // args.record_every)
    free = model.replace(kinetics=False, loading="free")
    state = init_state(free, args.seed, dtype=jnp.float64 if args.x64 else None)
    if args.relax_steps:
        state, _ = run(free, state, params, args.relax_steps)
    state = state.replace(step=state.step * 0, reference=state.positions)
    pull = free.replace(loading="velocity")
    if args.target is not None:
        start = params
    else:
        truth = params.replace(**_pairs(args.truth))
        validate(truth)
        _, traj = run(pull, state, truth, args.steps, record_every=args.record_every,
                      observables=("stress",))
        target = traj.records["stress"]
        start = truth.replace(**{n: getattr(truth, n) * (1 + args.perturb) for n in fit_names})
    folder = io.open_run_folder(args.out, "tune", vars_for_manifest(args),
                                overwrite=args.overwrite)
    objective = tune.curve_objective(pull, state, target, wrt=fit_names, n_steps=args.steps,
                                     record_every=args.record_every)
    res = tune.fit(objective, start, fit_names, n_iter=args.iterations)
    fitted = run(pull, state, res.params, args.steps, record_every=args.record_every,
                 observables=("stress", "strain"))[1].records
    io.write_json(folder / io.RESULT, {
        "fitted": {n: getattr(res.params, n) for n in fit_names},
        "start": {n: getattr(start, n) for n in fit_names}, "converged": res.converged,
        "history": res.history, "target": target, "fitted_curve": fitted["stress"],
        "strain": fitted["strain"], "versions": io.versions(),
    })
    import matplotlib.pyplot as plt

    from ..plotting import save

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    a.semilogy([h["loss"] for h in res.history])
    a.set(xlabel="iteration", ylabel="loss")
    b.plot(fitted["strain"], target, "k.", label="target")
    b.plot(fitted["strain"], fitted["stress"], "-", label="fit")
    b.set(xlabel="strain", ylabel=r"stress $\sigma/\kappa$")
    b.legend()
    save(fig, folder / "fit.png")
    print(f"fitted {({n: round(getattr(res.params, n), 6) for n in fit_names})}; wrote "
          f"{folder / io.RESULT} and {folder / 'fit.png'}")
    return 0


def register(sub) -> None:
    from ..cli import Formatter, command_help

    p = sub.add_parser("tune", help=command_help("tune"), description=__doc__,
                       formatter_class=Formatter)
    add_model_options(p)
    g = p.add_argument_group("fit")
    g.add_argument("--fit", action="append", metavar="NAME",
                   help="parameter to fit (repeatable; default kappa_inter and mobility)")
    g.add_argument("--target", help="target stress curve (.npy or text), one value per record")
    g.add_argument("--truth", action="append", metavar="NAME=VALUE",
                   help="synthesise the target from these parameter values (repeatable)")
    g.add_argument("--perturb", type=float, default=0.3,
                   help="relative perturbation of the start with --truth")
    g.add_argument("--steps", type=int, default=400, help="steps of the pull")
    g.add_argument("--record-every", type=int, default=20, help="steps between records")
    g.add_argument("--relax-steps", type=int, default=2000,
                   help="steps relaxing the frozen network before the pull")
    g.add_argument("--iterations", type=int, default=40, help="optimiser iterations")
    p.add_argument("--seed", type=int, default=0)
    add_out_option(p, "runs/tune")
    p.set_defaults(func=_tune)
