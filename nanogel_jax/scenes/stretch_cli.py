"""``nanogel stretch``: constant-velocity pulls of every P, with snapshots, trajectory and
movie of the first realisation (:mod:`nanogel_jax.scenes.stretch`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import io, units
from ..cli_core import model_and_params, vars_for_manifest
from .cli import (
    Notes,
    check_params,
    fitted_batch,
    progress_bar,
    stretch_config,
    sweep_point,
    sweep_values,
    units_record,
)
from .samples import Samples


def stretch_command(args) -> int:
    import jax.numpy as jnp

    from .. import plotting
    from ..state import member
    from .stretch import (
        load_checkpoint,
        pull_warnings,
        run_stretch,
        save_checkpoint,
        summarise,
        summary_in_units,
    )

    model, params = model_and_params(args, loading="velocity")
    Ps = sweep_values(args.P, [params.P])
    samples = Samples(args, model, Ps)
    check_params(params, P=Ps)
    if args.batch_size < 1:
        raise ValueError(f"--batch-size must be >= 1, got {args.batch_size}")
    config = stretch_config(args)
    # every P in one batch (member k * seeds + i: seed i of P number k) while their
    # seeds fit in --batch-size and in memory; --paired: every P prepares the same
    # realisations (same bonds and notch; the stable/labile draw is shared too), so P
    # compare pair by pair
    per_batch = min(len(Ps), max(1, args.batch_size // args.seeds))
    fit = fitted_batch(args, model, per_batch * args.seeds,
                       together=(args.seeds, "of one P (--seeds)", "lower --seeds"))
    per_batch = min(per_batch, fit // args.seeds)
    if args.trajectory:
        _check_writer(args.trajectory_format)
    params = config.pulling(params)  # the values the pull runs with (V in d/tau)
    label = units.labels(args.units)
    folder = io.open_run_folder(args.out or "runs/stretch", "stretch", vars_for_manifest(args),
                                resume=args.resume, overwrite=args.overwrite)
    print(samples.describe(model))
    steps = config.max_steps(model, params)
    rec_every = config.record_every(model, params)
    groups = [Ps[g:g + per_batch] for g in range(0, len(Ps), per_batch)]
    bar = progress_bar(args, len(groups) * steps, "stretch")
    seeds_of = {P: samples.seeds(0 if args.paired else k) for k, P in enumerate(Ps)}
    summaries, notes = {}, Notes()
    for group in groups:
        seeds = [s for P in group for s in seeds_of[P]]
        first = [k * args.seeds for k in range(len(group))]  # member 0 of every P
        # a host array: nothing is compiled before a damaged part is found
        p = params.replace(P=np.repeat(group, args.seeds).astype(jnp.result_type(float)))

        name = part_name(group)

        def pull(state, group=group, first=first, p=p, name=name):
            # checkpointed after every chunk (the batch, its records and the frames so
            # far): --resume continues an interrupted pull with the same numbers
            ckpt = folder / f"checkpoint_{name}.npz"
            frames = folder / f"checkpoint_{name}_frames.npz"
            before = {P: member(state, m) for P, m in zip(group, first, strict=True)}
            start, snaps = None, {P: [] for P in group}
            if ckpt.exists():
                state, *start = load_checkpoint(ckpt, model, state.positions.dtype)
                snaps = _load_frames(frames, model, group, start[1] // rec_every,
                                     state.positions.dtype)

            def on_chunk(state, records, done, rows):
                for P, m in zip(group, first, strict=True):  # while it is pulled
                    if np.any(rows == m):
                        row = int(np.flatnonzero(rows == m)[0])
                        snaps[P].append((done // rec_every, member(state, row)))
                _save_frames(frames, model, snaps)
                save_checkpoint(ckpt, model, state, records, done, rows)

            _, rec, _ = run_stretch(model, state, p, config, progress=bar,
                                    snapshot_member=None, start=start, on_chunk=on_chunk)
            for k, P in enumerate(group):
                one = {key: r[first[k]:first[k] + args.seeds] for key, r in rec.items()}
                _pictures(args, model, folder, P, seeds_of[P][0], one, snaps[P], before[P])
            return rec

        arrays = sweep_point(folder, name, samples, model, p, seeds, pull, bar, steps)
        for path in (folder / f"checkpoint_{name}.npz",
                     folder / f"checkpoint_{name}_frames.npz"):
            path.unlink(missing_ok=True)  # the part holds what they held
        for k, P in enumerate(group):
            one = {key: v[first[k]:first[k] + args.seeds] for key, v in arrays.items()}
            summaries[P] = summary_in_units(summarise(one), args.units, params)
            notes.add(f"P = {P:g}", one, seeds_of[P])
    if bar:
        bar.close()
    warned = {P: pull_warnings(s) for P, s in summaries.items()}
    result = {
        "command": "stretch", "versions": io.versions(), "params": params.to_dict(),
        "preparation": samples.preparation(model),
        **units_record(args, params), "P": Ps,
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
        "fractured_realisations": "pulled until all had fractured (keep_fractured)"
                                  if config.keep_fractured else
                                  "leave the pull once their fracture is confirmed; the mean "
                                  "curves at each record are over those still pulled there "
                                  "(n_pulled)",
        "speed": config.speed, "record_every_steps": rec_every,
        "per_P": {f"{P:g}": _jsonable_summary(s) for P, s in summaries.items()},
        "warnings": {f"{P:g}": w for P, w in warned.items() if w},
        **notes.record(),
    }
    io.write_json(folder / io.RESULT, result)
    io.write_npz(folder / "result.npz", **{f"P{P:g}_{k}": v for P, s in summaries.items()
                                           for k, v in s.items()})
    fig = plotting.stretch_figure(summaries, units=args.units, title=f"{model.topology.rows}x"
                               f"{model.topology.cols}, V = {config.speed:g} "
                               f"{label['speed']}, {args.seeds} seeds per P")
    plotting.save(fig, folder / "stretch.png")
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


def part_name(group) -> str:
    """The part of a batch of P values: ``P0.8_1`` for P = 0.8 and 1 pulled together."""
    return "P" + "_".join(f"{P:g}" for P in group)


def records_by_P(folder, Ps, n_seeds: int) -> dict[str, dict | None]:
    """Each P's per-realisation records (``f"{P:g}"`` -> arrays, ``None`` where not
    finished) from the parts of a stretch run folder, whichever batch held it (its
    ``n_seeds`` members at its position in the part's group)."""
    out: dict[str, dict | None] = {f"{P:g}": None for P in Ps}
    for path in sorted((Path(folder) / io.PARTS).glob("P*.npz")):
        group = path.stem[1:].split("_")
        arrays = io.load_part(folder, path.stem)
        for k, label in enumerate(group):
            if label in out:
                out[label] = {key: v[k * n_seeds:(k + 1) * n_seeds]
                              for key, v in arrays.items()}
    return out


def _save_frames(path, model, snaps) -> None:
    """The frames of a pull so far (``{P: [(records, member state)]}``), one file."""
    from .. import checkpoint

    arrays, where = {}, []
    for P, frames in snaps.items():
        for n, st in frames:
            f = len(where)
            where.append((P, n))
            arrays.update({f"f{f}_{k}": v for k, v in checkpoint.state_arrays(model, st).items()})
    io.write_npz(path, frame_P=np.asarray([P for P, _ in where], float),
                 frame_records=np.asarray([n for _, n in where], int), **arrays)


def _load_frames(path, model, group, records: int, dtype) -> dict:
    """The frames of :func:`_save_frames` up to ``records`` (the checkpoint's)."""
    from .. import checkpoint

    snaps = {P: [] for P in group}
    if not path.exists():
        return snaps
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    for f, (P, n) in enumerate(zip(arrays["frame_P"], arrays["frame_records"], strict=True)):
        if n > records:
            continue  # written after the checkpoint it belongs to
        prefix = f"f{f}_"
        one = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
        st = checkpoint.state_from_arrays(one, model, dtype, source=str(path))
        snaps[min(group, key=lambda x: abs(x - P))].append((int(n), st))
    return snaps


def _pictures(args, model, folder, P, seed, rec, snaps, before):
    """Snapshots, trajectory and movie of the first realisation of ``P``."""
    from .. import plotting, trajectory

    _stretch_snapshots(model, rec, snaps, before, folder / f"snapshots_P{P:g}.png", seed)
    frames, info = _frames(model, snaps, before, seed)
    if args.trajectory:
        trajectory.write(folder / f"trajectory_P{P:g}.{args.trajectory_format}", frames, info)
    if args.movie:
        plotting.movie(model, frames, [f"P = {P:g}, seed {seed}: strain {i['strain']:.3f}"
                                       for i in info], folder / f"movie_P{P:g}.gif")


def _frame_strain(model, frame) -> float:
    """The strain of a frame, read from its positions (a frame taken at the end of the
    chunk in which the member left the pull lies past its last record)."""
    from ..observables import strain

    return float(strain(model, frame, None))


def _stretch_snapshots(model, rec, snaps, before, path, seed):
    """Member 0 before the pull, at the chunk end nearest the stress peak, and at the end
    of its pull."""
    from .. import plotting

    i_peak = int(np.argmax(rec["stress"][0]))
    during = min(snaps, key=lambda s: abs(s[0] - 1 - i_peak))
    after = snaps[-1]
    fig = plotting.snapshots_figure(model, [before, during[1], after[1]], [
        f"seed {seed}: before the pull",
        f"near the stress peak, strain {_frame_strain(model, during[1]):.3f}",
        f"end, strain {_frame_strain(model, after[1]):.3f}"])
    plotting.save(fig, path)


def _frames(model, snaps, before, seed):
    """Member 0 before the pull and at every chunk end, with the frames' strain and seed."""
    return ([before] + [s for _, s in snaps],
            [{"strain": 0.0, "seed": seed}] + [{"strain": _frame_strain(model, s), "seed": seed}
                                               for _, s in snaps])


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
