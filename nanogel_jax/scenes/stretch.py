r"""Constant-velocity stretch (docs/model.md s.4, scene 3): stress-strain and fracture strain.

The right edge is fixed and the left edge moves at :math:`-2V` in :math:`\Delta/\tau`
(``V`` in :math:`d/\tau`, :math:`d = 2\Delta`), placed from the step counter. Along the
pull every ``record_every`` steps the scene records

* strain :math:`\varepsilon = (L - L_0)/L_0` (mean x of the right-edge nodes minus that
  of the left-edge nodes);
* engineering stress :math:`\sigma = -\sum_{i\in\text{right edge}} F^{net}_{i,x} / H_0`
  in units of :math:`\kappa`: the x-force the network exerts on the fixed right-edge
  nodes (the clamp's reaction, tension positive) divided by the undeformed height
  :math:`H_0` (top-most minus bottom-most node y);
* the viscous drag :math:`\sigma_{drag} = -\sum_{\text{free}} F^{net}_{i,x}/H_0` (same
  normalisation), the stress at the moving clamp minus that at the fixed clamp;
* :math:`N_{total}, N_{stable}, N_{labile}`, :math:`P(\varepsilon) = N_{stable}/N_{total}`,
  the labile saturation :math:`s = N_{labile}/N_{labile}^{max}` with
  :math:`N_{labile}^{max} = \lfloor N_p v_{inter}/2\rfloor - N_{stable}`, and whether the
  left edge is still joined to the right edge.

Fracture strain :math:`\varepsilon_b`: where the stress drops to zero for good. Stress
reaches the fixed right edge only through bonded paths from the moving left edge, so
the load-bearing stress vanishes for good exactly when the sample is disconnected
for good; what the right-edge record shows after that moment is the elastic recoil of
the detached piece relaxing to zero (no load path remains, only its stored strain).
:math:`\varepsilon_b` is therefore the strain of the first record from which on the left
edge stays disconnected from the right edge until the end of the pull, confirmed by
``confirm_strain`` of further pull (cavities bridged by reforming labile bonds can
reconnect the sample, so a first disconnection is not final).

A realisation whose fracture is confirmed leaves the pull (:func:`confirmation_record`):
its records after the one that confirmed it repeat that record (``pulled_records`` says
how many it was pulled for), and once few enough are left the batch is compacted to the
next of the sizes :math:`B, B/2, B/4, \dots` (:mod:`nanogel_jax.sweep`), so a
fractured realisation stops costing work. Every record and fracture strain of a member
is that of the member pulled alone, whatever its batchmates and chunk length. The pull
ends once every member has left it, or at ``max_strain``. ``keep_fractured`` keeps every
member in the pull until all are confirmed (its records past the fracture then show the
recoil of the detached piece); the records up to each confirmation are the same.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from ..analysis import statistics
from ..switches import option_field
from ..units import labels, speed_to_model, stress_from_model, validate_units

if TYPE_CHECKING:  # the configuration is read by the command line before jax-md is needed
    from ..model import Model
    from ..params import Params

# Stress-valued entries of :func:`summarise` (sigma/kappa in the model's reading).
STRESS_SUMMARIES = ("stress_mean", "stress_std", "drag_stress_mean", "drag_stress_std",
                    "peak_stress", "drag_at_peak")
RECORDED = ("strain", "stress", "drag_stress", "n_total", "n_stable", "n_labile",
            "stable_fraction", "labile_saturation", "fractured")


@dataclasses.dataclass(frozen=True)
class Stretch:
    r"""Static configuration of a constant-velocity stretch (plain Python numbers).

    The pulling speed ``speed`` is stated in the units reading ``units``
    (:mod:`nanogel_jax.units`): ``"intra"``, the model's :math:`d/\tau` (Python's
    reading, the default here), or ``"bond"``, :math:`d/\tau_{bond}` (the command
    line's default reading, in which the default ``speed = 1e-3`` is the publication's
    pull, :math:`1.67\times10^{-4}\,d/\tau` at :math:`\kappa_{inter}/\kappa = 1/6`).
    :func:`run_stretch` pulls at :meth:`model_speed`, which it hands to the motion as
    ``Params.speed``.

    Every field's ``metadata["help"]`` is the help line of its option (``--speed``,
    ``--max-strain``, ...; ``chunk_records`` is ``--frame-every`` of ``nanogel stretch``).
    """

    speed: float = option_field(
        1e-3, "pulling speed V (d/tau_bond, d = 2 Delta; d/tau with --units intra)")
    units: str = option_field("intra", "reading of speed: intra (d/tau) or bond "
                              "(d/tau_bond)")
    max_strain: float = option_field(0.6, "end of the pull if not all have fractured")
    record_strain: float = option_field(0.002, "strain between records")
    chunk_records: int = option_field(
        5, "records per chunk (progress, checkpoint and early-stop granularity; it runs "
        "as compiled calls of at most 20,000 steps or one record)")
    confirm_strain: float = option_field(
        0.01, "strain over which a sample must stay disconnected for its fracture to count "
        "(it then leaves the pull)")
    keep_fractured: bool = option_field(
        False, "keep pulling every realisation until all have fractured (records past a "
        "fracture then show the recoil of the detached piece; by default a fractured "
        "realisation leaves the pull and its later records repeat the one that confirmed "
        "it)")

    def __post_init__(self):
        """Refuse values that cannot give a fracture strain: non-finite or not > 0, no
        record before ``max_strain``, or no room to confirm a fracture before it."""
        validate_units(self.units)
        for name in ("speed", "max_strain", "record_strain", "confirm_strain"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not isinstance(self.keep_fractured, bool):
            raise ValueError(f"keep_fractured must be True or False, got "
                             f"{self.keep_fractured!r}")
        if not (isinstance(self.chunk_records, int) and self.chunk_records >= 1):
            raise ValueError(f"chunk_records must be an integer >= 1, got {self.chunk_records}")
        if self.record_strain > self.max_strain:
            raise ValueError(f"record_strain ({self.record_strain:g}) must not exceed "
                             f"max_strain ({self.max_strain:g})")
        if self.confirm_strain >= self.max_strain:
            raise ValueError(f"confirm_strain ({self.confirm_strain:g}) must be below "
                             f"max_strain ({self.max_strain:g}): a fracture is confirmed "
                             "only by that much further pull before the end")

    def model_speed(self, params: Params) -> float:
        r""":math:`V` in the model's :math:`d/\tau` (``params`` gives
        :math:`\kappa_{inter}/\kappa` for the ``"bond"`` reading)."""
        return float(speed_to_model(self.speed, self.units, params))

    def pulling(self, params: Params) -> Params:
        """``params`` with ``speed`` set to :meth:`model_speed`, the speed of the clamp.

        ``params.speed`` must be 0 (its default) or already that speed (in its own
        precision): the pulling speed has its one home here."""
        v = self.model_speed(params)
        given = np.asarray(params.speed)
        if given.ndim or not (given == 0 or given == np.asarray(v, given.dtype)):
            raise ValueError(f"params.speed = {given} d/tau, but the stretch pulls at "
                             f"Stretch.speed = {self.speed:g} {labels(self.units)['speed']} "
                             f"({v:g} d/tau): set the speed in the Stretch configuration")
        return params.replace(speed=v)

    def steps_per_strain(self, model: Model, params: Params) -> float:
        r"""Steps per unit strain: :math:`L_0 / (d V \Delta t)`, :math:`d = 2\Delta`."""
        from ..lattice import UNIT_DIAMETER

        return model.topology.length0 / (UNIT_DIAMETER * self.model_speed(params)
                                         * float(params.dt))

    def record_every(self, model: Model, params: Params) -> int:
        return max(1, round(self.record_strain * self.steps_per_strain(model, params)))

    def max_steps(self, model: Model, params: Params) -> int:
        rec = self.record_every(model, params)
        n = math.ceil(self.max_strain * self.steps_per_strain(model, params) / rec)
        return n * rec


def fracture_strain(strain, fractured, confirm_strain: float):
    r"""Fracture strain of each realisation from its records, ``(B,)`` (NaN: not fractured).

    Args:
        strain, fractured: records ``(B, n)``.
        confirm_strain: the member must be disconnected from record ``f`` to the last
            record, and the strain must have grown by at least this much since ``f``.

    :math:`\varepsilon_b` is the strain at record ``f``, the first of that final run.
    """
    strain, fractured = np.atleast_2d(strain), np.atleast_2d(fractured).astype(bool)
    out = np.full(strain.shape[0], np.nan)
    for b in range(strain.shape[0]):
        if not fractured[b, -1]:
            continue
        intact = np.nonzero(~fractured[b])[0]
        f = intact[-1] + 1 if intact.size else 0
        if strain[b, -1] - strain[b, f] >= confirm_strain:
            out[b] = strain[b, f]
    return out


def confirmation_record(strain, fractured, confirm_strain: float) -> np.ndarray:
    r"""``(B,)`` index of the record at which each realisation's fracture is first
    confirmed (-1: not yet): the first record ``k`` at which the member has been
    disconnected since record ``f`` (that run's first record) and
    :math:`\varepsilon_k - \varepsilon_f \ge` ``confirm_strain``. Its fracture strain is
    then :math:`\varepsilon_f`, :func:`fracture_strain` of its records up to ``k``."""
    strain, fractured = np.atleast_2d(strain), np.atleast_2d(fractured).astype(bool)
    out = np.full(strain.shape[0], -1)
    for b in range(strain.shape[0]):
        f = 0
        for k in range(strain.shape[1]):
            if not fractured[b, k]:
                f = k + 1
            elif strain[b, k] - strain[b, f] >= confirm_strain:
                out[b] = k
                break
    return out


def run_stretch(model: Model, state, params: Params, config: Stretch = Stretch(),
                progress=False, snapshot_member: int | None = 0, start=None, on_chunk=None):
    """Pull a batch of prepared realisations at ``config.speed`` until all have fractured.

    Args:
        model: a model with ``loading="velocity"``.
        state: prepared batch (``prepare``), stacked along a leading axis.
        params: scalar parameters; a leaf may hold one value per member. Its ``speed``
            is set from ``config`` (:meth:`Stretch.pulling`).
        config: the :class:`Stretch` configuration: the speed and the records.
        progress: ``True`` for a tqdm bar over chunks, or a tqdm instance to update.
        snapshot_member: keep this member's state at every chunk end while it is pulled
            (for snapshots; the last is that of the chunk that confirmed its fracture).
        start: ``(records, steps done, rows)`` of an interrupted pull whose ``state``
            (its checkpoint, :func:`load_checkpoint`) this is, to continue it with the
            numbers of an uninterrupted pull.
        on_chunk: ``on_chunk(state, records, steps done, rows)`` after every chunk (to
            write a checkpoint): ``records`` maps each name of :data:`RECORDED` to
            ``(B, n)`` so far, ``rows`` is the member pulled in each row of the running
            ``state`` in that chunk (-1: a padding row, or one whose member had left).

    Returns:
        ``(state, records, snapshots)``: records maps each name of :data:`RECORDED` to
        ``(B, n)``, ``"fracture_strain"`` to ``(B,)`` and ``"pulled_records"`` to
        ``(B,)`` (the records each member was pulled for; the later ones repeat its
        last); snapshots is a list of ``(number of records so far, state of the
        member)``.
    """
    from .. import sweep
    from ..state import member

    if model.loading != "velocity":
        raise ValueError(f"the stretch scene needs model.loading='velocity', got "
                         f"{model.loading!r}")
    if np.ndim(state.step) != 1:
        raise ValueError("run_stretch takes a batch of realisations (ng.stack_states)")
    params = config.pulling(params)
    rec = config.record_every(model, params)
    total = config.max_steps(model, params)
    bar = progress
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="step",
                   desc=f"stretch V={config.speed:g} {labels(config.units)['speed']}")
    if start is not None and len(start) == 2:  # a pull of a batch of its own members
        start = (*start, np.arange(len(start[0]["strain"])))

    def leave(state, records, count, rows, left):
        if config.keep_fractured:  # all at once, when the last fracture is confirmed
            n = records["strain"].shape[1]
            return np.full_like(left, n - 1) if np.all(np.isfinite(fracture_strain(
                records["strain"], records["fractured"], config.confirm_strain))) else left
        running = left < 0
        left = left.copy()
        left[running] = confirmation_record(records["strain"][running],
                                            records["fractured"][running],
                                            config.confirm_strain)
        return left

    snapshots = []

    def chunk_done(state, records, done, rows):
        if on_chunk is not None:
            on_chunk(state, records, done, rows)
        if snapshot_member is not None and np.any(rows == snapshot_member):
            snapshots.append((done // rec, member(state, int(np.flatnonzero(
                rows == snapshot_member)[0]))))

    if bar and start is not None:
        bar.update(int(start[1]))
    state, records, left, done = sweep.run(
        model, state, params, total, record_every=rec,
        chunk_steps=rec * config.chunk_records, observables=RECORDED, leave=leave,
        start=start, on_chunk=chunk_done, progress=bar)
    if bar:  # all fractured before max_strain: the rest of the pull counts as done
        bar.update(total - done)
        if progress is True:
            bar.close()
    pulled = np.where(left >= 0, left + 1, records["strain"].shape[1])
    # the records end with the last member's confirmation (the rest of its chunk repeats)
    records = {k: r[:, :int(pulled.max())] for k, r in records.items()}
    records["fracture_strain"] = fracture_strain(records["strain"], records["fractured"],
                                                 config.confirm_strain)
    records["pulled_records"] = pulled
    return state, records, snapshots


def save_checkpoint(path, model: Model, state, records: dict, done: int, rows) -> None:
    """Write a pull's checkpoint: the running batch after ``done`` steps, its records so
    far and the member of each of its rows (as :func:`run_stretch` passes them to
    ``on_chunk``)."""
    from .. import checkpoint, io

    io.write_npz(path, done=done, rows=np.asarray(rows), **checkpoint.state_arrays(model, state),
                 **{f"rec_{k}": records[k] for k in RECORDED})


def load_checkpoint(path, model: Model, dtype):
    """``(state, records, steps done, rows)`` of a checkpoint of :func:`save_checkpoint`;
    the last three are :func:`run_stretch`'s ``start``."""
    from .. import checkpoint
    from ..model import init_state

    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    if "header" not in arrays:  # a checkpoint of the first format: float32 leaves only
        arrays["header"] = checkpoint.state_arrays(model, init_state(model, 0))["header"]
    state = checkpoint.state_from_arrays(arrays, model, dtype, source=str(path))
    records = {k: arrays[f"rec_{k}"] for k in RECORDED}
    # a checkpoint written before members left the pull: every row its own member
    rows = arrays.get("rows", np.arange(len(records["strain"])))
    return state, records, int(arrays["done"]), rows


def summarise(records) -> dict:
    """Mean and spread over realisations of one batch (arrays over the record axis): at
    every record over the members still pulled there (``n_pulled``; all of them where
    ``records`` has no ``pulled_records``)."""
    eps_b = records["fracture_strain"]
    ok = np.isfinite(eps_b)
    n = int(ok.sum())
    shape = np.shape(records["strain"])
    pulled = np.asarray(records.get("pulled_records", np.full(shape[0], shape[1])))
    mask = np.arange(shape[1])[None, :] < pulled[:, None]
    count = mask.sum(axis=0)

    def band(name):
        x = np.where(mask, np.asarray(records[name], float), 0.0)
        # NaN at the records no member was pulled to (all had left)
        mean = np.where(count > 0, x.sum(axis=0) / np.maximum(count, 1), np.nan)
        var = np.where(mask, (x - mean) ** 2, 0.0).sum(axis=0) / np.maximum(count - 1, 1)
        return mean, np.where(count > 1, np.sqrt(var), 0.0)

    out = {"strain": band("strain")[0], "n_pulled": count}
    for name, key in (("stress", "stress_mean"), ("drag_stress", "drag_stress_mean"),
                      ("n_total", "n_total_mean"), ("n_stable", "n_stable_mean"),
                      ("n_labile", "n_labile_mean"), ("stable_fraction", "P_of_strain"),
                      ("labile_saturation", "saturation_of_strain")):
        mean, std = band(name)
        out[key] = mean
        out[key.removesuffix("_mean") + "_std"] = std
    out["fracture_strain"] = eps_b
    out["n_fractured"] = n
    out["fracture_strain_mean"], out["fracture_strain_sem"], _ = statistics.mean_sem(eps_b)
    peak, i_peak = peak_before_fracture(records)
    out["peak_stress"] = peak
    out["drag_at_peak"] = np.asarray(records["drag_stress"], float)[np.arange(len(peak)), i_peak]
    return out


def peak_before_fracture(records) -> tuple[np.ndarray, np.ndarray]:
    """``(peak stress, its record index)`` of every member over the records up to its
    fracture strain (all records where it did not fracture): what the fixed edge reads
    after the disconnection is the recoil of the detached piece, not the material."""
    stress = np.asarray(records["stress"], float)
    strain = np.asarray(records["strain"], float)
    eps_b = np.asarray(records["fracture_strain"], float)[:, None]
    held = ~np.isfinite(eps_b) | (strain <= eps_b)
    held[:, 0] = True  # a member fractured at its first record keeps that record
    i_peak = np.where(held, stress, -np.inf).argmax(axis=1)
    return stress[np.arange(len(stress)), i_peak], i_peak


# A pull whose drag before the peak reaches this share of the peak stress is
# drag-dominated: the fixed edge sees a fraction of the force at the moving clamp.
DRAG_SHARE = 0.5


def pull_warnings(summary: dict, share: float = DRAG_SHARE) -> list[str]:
    r"""What makes a pull's results untrustworthy as a material property: realisations
    disconnected already at the first record (the prepared sample had fallen apart, so
    their fracture strain is the first record's strain and measures nothing); the mean
    drag before the mean stress peak above ``share`` of that peak
    (:math:`\max_{\varepsilon \le \varepsilon_{peak}} \sigma_{drag} > s\,\sigma_{peak}`);
    or a fixed-edge stress that never becomes positive (no realisation is pulled into
    tension before it fails). Empty when none holds. (The peak and the drag are those of
    the seed-averaged curves, ``stress_mean`` and ``drag_stress_mean``.)"""
    stress, drag = np.asarray(summary["stress_mean"]), np.asarray(summary["drag_stress_mean"])
    i = int(np.argmax(stress))
    peak = float(stress[i])
    out = []
    eps_b = np.asarray(summary["fracture_strain"], float)
    first = float(np.asarray(summary["strain"])[0])
    at_once = np.flatnonzero(np.isfinite(eps_b) & (eps_b <= first))
    if at_once.size:
        out.append(f"{at_once.size} of {eps_b.size} realisation(s) {at_once.tolist()} were "
                   f"disconnected at the first record (strain {first:.3g}): the prepared "
                   "sample had fallen apart before the pull, so that fracture strain measures "
                   "nothing (check --kT, --U0_labile and --U0_stable; `nanogel preparation` "
                   "counts disconnected samples)")
    if not np.any(np.asarray(summary["peak_stress"]) > 0):
        out.append("the fixed-edge stress never becomes positive: no realisation is pulled "
                   "into tension before it fails (a slower pull lets the sample relax)")
    elif float(np.max(drag[:i + 1])) > share * peak:
        out.append(f"drag-dominated pull: the seed-averaged viscous drag before the peak "
                   f"rises to "
                   f"{float(np.max(drag[:i + 1])) / peak:.2f} of the peak stress (warning "
                   f"above {share:g}); the fixed edge sees a fraction of the clamp's force, "
                   "so pull slower to measure the material")
    return out


def summary_in_units(summary: dict, units: str, params: Params) -> dict:
    r"""``summary`` with its :data:`STRESS_SUMMARIES` in the reading ``units``:
    :math:`\sigma/\kappa_{bond} = (\sigma/\kappa)\,\kappa/\kappa_{inter}` for ``"bond"``
    (:mod:`nanogel_jax.units`); ``"intra"`` returns the same values."""
    return {k: stress_from_model(v, units, params) if k in STRESS_SUMMARIES else v
            for k, v in summary.items()}
