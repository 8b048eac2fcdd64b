r"""A paired constant-velocity pull as data: :class:`PairedPull`, run by :func:`run_pull`.

One experiment pulls the same prepared realisations (seeds) at every stable fraction
P in one batch (member ``k = i_P * n_seeds + i_seed``), so the P compare seed by seed.
Preparation always uses the default integrator (RK4, :math:`\Delta t = 0.01\tau`, float32)
and the experiment's chemistry; only the pull uses ``integrator``/``dt``, so two
experiments that differ only there start from identical networks and the same draws.

A speed is stated in the experiment's units reading (``nanogel_jax/units.py``) and
converted to :math:`d/\tau` before anything runs; reported stresses are converted back.

The run folder holds ``experiment.json`` (the configuration), ``checkpoint.npz`` (the
batch state and the records so far, rewritten after every chunk: an interrupted run
resumes from its last chunk with the numbers of an uninterrupted one), ``wall.json``
(the wall time spent on it, over every run that resumed it) and, once finished,
``result.json`` and ``records.npz``. :func:`pull_status` reads how far a pull is.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import io, units
from ..analysis import statistics
from ..model import init_state, make_model
from ..params import Params, validate
from ..scenes.prepare import prepare
from ..scenes.stretch import (
    Stretch,
    load_checkpoint,
    run_stretch,
    save_checkpoint,
    summarise,
    summary_in_units,
)
from ..state import stack_states

CONFIG = "experiment.json"
CHECKPOINT = "checkpoint.npz"
WALL = "wall.json"


@dataclasses.dataclass(frozen=True)
class PairedPull:
    """A paired stretch of ``rows x cols`` samples (see the module docstring).

    Attributes:
        speed: pulling speed V in ``units`` (``d/tau`` or ``d/tau_bond``).
        params: extra :class:`~nanogel_jax.Params` values, ``(("name", value), ...)``,
            of the pull (not of the preparation).
    """

    rows: int
    cols: int
    speed: float
    units: str = "intra"
    chemistry: str = "pair"
    P: tuple[float, ...] = (0.8, 1.0)
    seeds: tuple[int, ...] = tuple(range(8))
    integrator: str = "rk4"
    dt: float = 0.01
    draw_substeps: int = 1
    max_strain: float = 0.6
    record_strain: float = 0.002
    confirm_strain: float = 0.01
    params: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        units.validate_units(self.units)
        if len(set(self.P)) != len(self.P) or not self.P:
            raise ValueError(f"P must be distinct values, got {self.P}")
        validate(self.pull_params(0.8))
        self.stretch()  # refuses a speed or strain that cannot pull

    def pull_params(self, P) -> Params:
        return Params(**dict(self.params)).replace(P=P, dt=self.dt)

    @property
    def model_speed(self) -> float:
        """V in the model's :math:`d/\\tau`."""
        return self.stretch().model_speed(self.pull_params(0.8))

    def stretch(self) -> Stretch:
        return Stretch(speed=self.speed, units=self.units, max_strain=self.max_strain,
                       record_strain=self.record_strain, confirm_strain=self.confirm_strain)

    def to_dict(self) -> dict:
        """The configuration as JSON data (``draw_substeps`` only where it is not 1, so
        the folders of pulls that drew their own numbers keep their configuration)."""
        d = json.loads(json.dumps(dataclasses.asdict(self)))
        if d["draw_substeps"] == 1:
            del d["draw_substeps"]
        return d

    @property
    def setting(self) -> str:
        """The pull's integrator, step and draws, as results name them."""
        draws = f" draws of {self.draw_substeps} substeps" if self.draw_substeps > 1 else ""
        return f"{self.integrator} dt={self.dt:g} float32{draws}"


def _members(exp: PairedPull):
    return [(P, s) for P in exp.P for s in exp.seeds]


def _prepared(exp: PairedPull):
    """The batch prepared with the default integrator and the experiment's chemistry."""
    model = make_model(exp.rows, exp.cols, loading="velocity", chemistry=exp.chemistry)
    members = _members(exp)
    P = jnp.asarray([p for p, _ in members], jnp.float32)
    state = stack_states([init_state(model, s) for _, s in members])
    return prepare(model, state, Params(P=P))


def run_pull(exp: PairedPull, folder: str | Path, progress: bool = False) -> dict:
    """Run (or resume, or reread when finished) ``exp`` in ``folder``; returns the result."""
    folder = Path(folder)
    if (folder / io.RESULT).exists():
        return io.read_json(folder / io.RESULT)
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / CONFIG).exists():
        if io.read_json(folder / CONFIG) != exp.to_dict():
            raise io.RunFolderError(f"{folder} holds another experiment ({CONFIG} differs)")
    else:
        io.write_json(folder / CONFIG, exp.to_dict())
    members = _members(exp)
    P = jnp.asarray([p for p, _ in members], jnp.float32)
    params = exp.pull_params(P)
    model = make_model(exp.rows, exp.cols, loading="velocity", chemistry=exp.chemistry,
                       integrator=exp.integrator, draw_substeps=exp.draw_substeps)
    t0 = time.perf_counter()
    if (folder / CHECKPOINT).exists():
        start = load_checkpoint(folder / CHECKPOINT, model, jnp.float32)
        wall0 = float(io.read_json(folder / WALL)["wall_s"])
    else:
        start = None
        wall0 = 0.0

    def on_chunk(state, records, done, rows):
        save_checkpoint(folder / CHECKPOINT, model, state, records, done, rows)
        io.write_json(folder / WALL, {"wall_s": wall0 + time.perf_counter() - t0})

    state = _prepared(exp) if start is None else start[0]
    _, records, _ = run_stretch(model, state, params, exp.stretch(), progress=progress,
                                snapshot_member=None, start=start[1:] if start else None,
                                on_chunk=on_chunk)
    wall = wall0 + time.perf_counter() - t0
    result = summarise_pull(exp, records, wall)
    io.write_npz(folder / "records.npz", **records)
    io.write_json(folder / io.RESULT, result)
    (folder / CHECKPOINT).unlink(missing_ok=True)  # the records hold everything it held
    return result


STATES = ("finished", "partial", "not started", "another experiment")


def pull_status(exp: PairedPull, folder: str | Path) -> dict:
    """Where ``exp`` stands in ``folder``, read from its files (nothing is compiled).

    ``state`` is one of :data:`STATES`: ``"finished"`` (``result.json``), ``"partial"``
    (a checkpoint that :func:`run_pull` resumes from), ``"not started"``, or ``"another
    experiment"`` (the folder's ``experiment.json`` differs). ``steps`` is the pull to
    ``max_strain``; ``done`` the steps run (``None`` once finished: a batch whose
    members all fractured stops before ``steps``), ``strain`` the last recorded strain,
    ``wall_s`` the wall time spent so far, and for a partial pull ``left_s`` the time
    the remaining steps take at the rate so far (an upper bound: fractured members
    leave the pull and the batch shrinks).
    """
    folder = Path(folder)
    model = make_model(exp.rows, exp.cols)
    steps = exp.stretch().max_steps(model, exp.pull_params(exp.P[0]))
    out = {"state": "not started", "steps": steps, "done": 0, "strain": 0.0,
           "max_strain": exp.max_strain, "wall_s": 0.0, "left_s": None}
    if (folder / CONFIG).exists() and io.read_json(folder / CONFIG) != exp.to_dict():
        return {**out, "state": "another experiment"}
    if (folder / io.RESULT).exists():
        res = io.read_json(folder / io.RESULT)
        strain = max(v["strain_end"] for v in res["per_P"].values())
        return {**out, "state": "finished", "done": None, "strain": strain,
                "wall_s": float(res["wall_s"])}
    if not (folder / CHECKPOINT).exists():
        return out
    with np.load(folder / CHECKPOINT) as data:  # two small arrays of the checkpoint
        done, strain = int(data["done"]), float(np.max(data["rec_strain"], initial=0.0))
    wall = float(io.read_json(folder / WALL)["wall_s"])
    return {**out, "state": "partial", "done": done, "strain": strain, "wall_s": wall,
            "left_s": wall / done * (steps - done) if done else None}


def _mean_sem(x) -> tuple[float, float]:
    return statistics.mean_sem(x)[:2]


def summarise_pull(exp: PairedPull, records: dict, wall_s: float) -> dict:
    """Per-P summaries, the paired difference of the first two P, all in ``exp.units``."""
    base = Params(**dict(exp.params))
    n = len(exp.seeds)
    per_P = {}
    eps_censored = {}
    for k, P in enumerate(exp.P):
        sl = slice(k * n, (k + 1) * n)
        rec = {name: np.asarray(v)[sl] for name, v in records.items()}
        s = summarise(rec)
        strain = np.asarray(rec["strain"], float)
        stress = np.asarray(rec["stress"], float)
        i_peak = stress.argmax(axis=1)
        eps_b = np.asarray(s["fracture_strain"], float)
        eps_censored[P] = np.where(np.isfinite(eps_b), eps_b, strain[:, -1])
        yield_strain = strain[np.arange(n), i_peak]
        per_P[f"{P:g}"] = {
            "fracture_strain": eps_b.tolist(),
            "n_fractured": int(s["n_fractured"]),
            "fracture_strain_mean_sem": _mean_sem(eps_b),
            "fracture_strain_censored_mean_sem": _mean_sem(eps_censored[P]),
            "peak_stress": units.stress_from_model(s["peak_stress"], exp.units, base).tolist(),
            "peak_stress_mean_sem": _mean_sem(units.stress_from_model(s["peak_stress"],
                                                                      exp.units, base)),
            "drag_at_peak_mean": float(np.mean(units.stress_from_model(
                s["drag_at_peak"], exp.units, base))),
            "yield_strain": yield_strain.tolist(),
            "yield_strain_mean_sem": _mean_sem(yield_strain),
            "n_total_start_end": [float(np.mean(rec["n_total"][:, 0])),
                                  float(np.mean(rec["n_total"][:, -1]))],
            "P_start_end": [float(np.mean(rec["stable_fraction"][:, 0])),
                            float(np.mean(rec["stable_fraction"][:, -1]))],
            "saturation_start_max": [float(np.mean(rec["labile_saturation"][:, 0])),
                                     float(np.mean(rec["labile_saturation"].max(axis=1)))],
            "strain_end": float(strain[:, -1].max()),
        }
    out = {"experiment": exp.to_dict(), "model_speed_d_per_tau": exp.model_speed,
           "units": exp.units, "units_labels": units.labels(exp.units),
           "units_factors": units.factors(exp.units, base),
           "integrator": exp.setting, "wall_s": wall_s,
           "versions": io.versions(), "per_P": per_P}
    if len(exp.P) >= 2:
        a, b = exp.P[0], exp.P[1]
        d = eps_censored[a] - eps_censored[b]
        out["paired"] = {"P": [a, b], "difference_censored": d.tolist(),
                         **statistics.paired(eps_censored[a], eps_censored[b])}
    return out


def pull_figure(folder: str | Path, png: str | Path):
    """The stretch figure (stress with its spread and drag, P(eps), s(eps)) of a finished
    pull, stresses in its units reading."""
    from ..plotting import save, stretch_figure

    folder = Path(folder)
    res = io.read_json(folder / io.RESULT)
    exp = PairedPull(**{k: tuple(map(tuple, v)) if k == "params" else
                        tuple(v) if isinstance(v, list) else v
                        for k, v in res["experiment"].items()})
    base = Params(**dict(exp.params))
    n = len(exp.seeds)
    with np.load(folder / "records.npz") as data:
        records = {k: data[k] for k in data.files}
    summaries = {P: summary_in_units(summarise({k: v[i * n:(i + 1) * n]
                                                for k, v in records.items()}),
                                     exp.units, base)
                 for i, P in enumerate(exp.P)}
    title = (f"{exp.rows}x{exp.cols}, V = {exp.speed:g} {units.labels(exp.units)['speed']}, "
             f"chemistry {exp.chemistry}, {res['integrator']}, {n} paired seeds")
    save(stretch_figure(summaries, title=title, units=exp.units), png)
