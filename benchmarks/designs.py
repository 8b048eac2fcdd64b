"""Wall time of the publication-size designs, as a user runs them (the command line
in-process, preparation, fracture checks and run folder included), on this machine.

Usage: ``python benchmarks/designs.py DESIGN [--work DIR] [--out ...json]``

* ``constant-stress``: ``nanogel weibull`` on 12x15, P = 0.5 .. 1.0 (6 values) x the 10
  default stresses x 8 seeds, horizon 1e4 steps, RK4 dt = 0.01: 4.8e6 sample-steps
  as designed (a realisation that fractures stops costing work, so fewer run).
* ``constant-stress-fast``, ``constant-stress-faster``: the same with ``--preset fast``
  (Euler dt = 0.02, the same 100 tau: 5000 steps, checks every 125) or ``--preset
  faster`` (Euler dt = 0.04: 2500 steps, checks every 50), compared with the
  ``constant-stress`` row
  where that design has run: for every (P, stress) the exact 95% binomial interval of
  the default's p_b and whether the fast p_b lies in it, and the maximum-likelihood
  sigma_b of every P from both with their intervals. The two settings prepare the same
  networks (same seeds, same digests, checked) but draw their kinetics at different
  steps, so the comparison is statistical.
* ``constant-stress-fast-prepared``: the ``fast`` design with ``--prepare-with preset``,
  its samples prepared with Euler dt = 0.02 too (500 steps, the same 10 tau), compared
  with the ``constant-stress`` row in the same way; its networks differ from the
  default's in their positions (no digest is shared), so only the statistics compare.
* ``stretch``, ``stretch-fast``, ``stretch-faster``: ``nanogel stretch`` on 12x15 at
  V = 1e-3 d/tau (``--units intra``), P = 0.8 and 1.0 paired, 8 seeds, to strain 0.6,
  with the default integrator (RK4 dt = 0.01) and with ``--preset fast`` or ``faster``
  (compared with the ``stretch`` row, seed by seed); a
  realisation leaves the pull once its fracture is confirmed, so the executed
  sample-steps are those of the realisations while they were pulled. The same with
  the suffix ``-seeds8-15`` (``--seed0 8``): a second block of seeds; the
  ``stretch_validation`` entry of the JSON pools each preset's comparison over the
  blocks both it and the default have run.
* ``stretch-keep-fractured``: the RK4 stretch with ``--keep-fractured``, every
  realisation pulled until all have fractured (the batch of 16 throughout).

Each design runs in its own run folder under ``--work`` (default
``benchmarks/runs/``, not committed) and can be interrupted and continued with
``--resume``: the wall time then adds up the sessions (``wall.json`` in the folder).
Its row is written into ``benchmarks/results/designs.json`` (other rows kept), with
the machine, the load average and the numbers the design produced. Nothing here is
asserted.

The design compiles every program it runs, as a first command on a machine does (the
command line in-process, without the persistent compilation cache of the ``nanogel``
console script). ``--warm`` also measures a later command: it runs the design with
a persistent compilation cache in a fresh temporary folder (the row's ``wall_s``: the
first command, which writes the cache), then, the in-process caches cleared, again in
the same folder (``wall_warm_s``: a command that reads its programs back, still tracing
them, as the console script's second command of the same design does); its row is
``DESIGN-warm``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from nanogel_jax import cores  # noqa: E402

# the command line's CPU layout, before an import starts JAX's backend (jax-md's does)
cores.use_cpu_cores()
from throughput import machine  # noqa: E402

from nanogel_jax.cli import main  # noqa: E402

FAST_PRESETS = ("fast", "faster")
# seed blocks of the stretch: the first eight seeds, then seeds 8-15 (pooled with them)
STRETCH_BLOCKS = {"": [], "-seeds8-15": ["--seed0", "8"]}


def _preset(name: str) -> str:
    return "" if name == "default" else f"-{name}"


def _preset_options(name: str) -> list[str]:
    return [] if name == "default" else ["--preset", name]


def stretch_design(design: str) -> tuple[str, str] | None:
    """``(preset, block)`` of a stretch design (``stretch-fast-seeds8-15``: ``("fast",
    "-seeds8-15")``), ``None`` for another design."""
    for name in ("default", *FAST_PRESETS):
        for block in STRETCH_BLOCKS:
            if design == f"stretch{_preset(name)}{block}":
                return name, block
    return None
SAMPLE = ["--rows", "12", "--cols", "15", "--no-progress"]
P_DESIGN = ["--P", "0.5", "--P", "0.6", "--P", "0.7", "--P", "0.8", "--P", "0.9", "--P", "1.0"]
STRETCH = [*SAMPLE, "--P", "0.8", "--P", "1.0", "--paired", "--seeds", "8", "--units",
           "intra", "--speed", "1e-3", "--max-strain", "0.6"]
DESIGNS = {
    "constant-stress": ("weibull", [*SAMPLE, *P_DESIGN, "--seeds", "8", "--horizon", "10000"]),
    **{f"constant-stress-{n}": ("weibull", [*SAMPLE, *P_DESIGN, "--seeds", "8",
                                             "--preset", n]) for n in FAST_PRESETS},
    "constant-stress-fast-prepared": ("weibull", [*SAMPLE, *P_DESIGN, "--seeds", "8",
                                                  "--preset", "fast", "--prepare-with",
                                                  "preset"]),
    **{f"stretch{_preset(n)}{block}": ("stretch", [*STRETCH, *seed0, *_preset_options(n)])
       for n in ("default", *FAST_PRESETS) for block, seed0 in STRETCH_BLOCKS.items()},
    "stretch-keep-fractured": ("stretch", [*STRETCH, "--keep-fractured"]),
}


def _sample_steps(command: str, folder: Path, result: dict) -> dict:
    """Designed and executed loading sample-steps of the finished run (a fractured
    constant-stress realisation stops at its fracture check; a stretch batch runs
    until all of it has fractured)."""
    if command == "weibull":
        horizon = result["horizon_steps"]
        parts = [np.load(p) for p in sorted((folder / "parts").glob("stream-*.npz"))]
        stopped = np.concatenate([p["stopped"] for p in parts])
        stop_step = np.concatenate([p["stop_step"] for p in parts])
        return {"designed": int(stopped.size * horizon),
                "executed": int(np.where(stopped, stop_step, horizon).sum())}
    # a stretch: the steps every realisation was pulled for (it leaves once its
    # fracture is confirmed; n_pulled counts those still pulled at each record)
    records = np.load(folder / "result.npz")
    if f"P{result['P'][0]:g}_n_pulled" not in records:  # every member to the end
        n_records = len(records[f"P{result['P'][0]:g}_strain"])
        members = len(result["P"]) * len(next(iter(result["seeds"].values())))
        return {"executed": int(n_records * result["record_every_steps"] * members)}
    pulled = sum(int(records[f"P{P:g}_n_pulled"].sum()) for P in result["P"])
    return {"executed": pulled * result["record_every_steps"]}


def _members(folder: Path) -> dict[str, np.ndarray]:
    """Every member's outcome from the stream parts of a constant-stress run folder."""
    parts = [np.load(p) for p in sorted((folder / "parts").glob("stream-*.npz"))]
    order = np.argsort(np.concatenate([p["member"] for p in parts]))
    return {k: np.concatenate([p[k] for p in parts])[order]
            for k in ("stopped", "stop_step", "digest")}


def compare_constant_stress(fast: Path, default: Path, same_networks: bool = True) -> dict:
    """The fast constant-stress design against the default one (see the module
    docstring): per (P, stress) whether the fast p_b lies in the exact 95% binomial
    interval of the default's, and sigma_b of every P from both. ``same_networks``:
    refuse two designs that did not prepare the same networks (``False`` for a design
    prepared with its own integrator)."""
    from scipy.stats import binomtest

    a, b = (json.loads((f / "result.json").read_text()) for f in (fast, default))
    ma, mb = _members(fast), _members(default)
    same = int(np.sum(ma["digest"] == mb["digest"]))
    if same_networks and same != ma["digest"].size:
        raise ValueError(f"{fast} and {default} did not prepare the same networks")
    both = ma["stopped"] & mb["stopped"]
    dt = (a["params"]["dt"], b["params"]["dt"])
    lag = ma["stop_step"][both] * dt[0] - mb["stop_step"][both] * dt[1]
    members = {"n": int(ma["stopped"].size), "same_network": same,
               "outcome_differs": int(np.sum(ma["stopped"] != mb["stopped"])),
               "fracture_time_tau": [float(np.mean(ma["stop_step"][both] * dt[0])),
                                     float(np.mean(mb["stop_step"][both] * dt[1]))],
               "fracture_time_difference_tau": {"mean": float(np.mean(lag)),
                                                "sd": float(np.std(lag, ddof=1)),
                                                "largest": float(np.max(np.abs(lag)))},
               "check_tau": [a["check_every_steps"] * dt[0], b["check_every_steps"] * dt[1]]}
    points, inside = [], 0
    for P, e in b["per_P"].items():
        for i, sigma in enumerate(e["sigma"]):
            k_fast, k = a["per_P"][P]["n_broken"][i], e["n_broken"][i]
            ci = binomtest(k, e["n"]).proportion_ci(method="exact")
            ok = ci.low <= k_fast / e["n"] <= ci.high
            inside += ok
            points.append({"P": P, "sigma": sigma, "n": e["n"], "broken_fast": k_fast,
                           "broken_default": k, "default_ci95": [ci.low, ci.high],
                           "inside": bool(ok)})
    sb = {name: r["sigma_b_of_P"] for name, r in (("fast", a), ("default", b))}
    return {"members": members, "points": points, "inside": int(inside),
            "n_points": len(points),
            "broken_fast": int(sum(q["broken_fast"] for q in points)),
            "broken_default": int(sum(q["broken_default"] for q in points)),
            "sigma_b": {"P": sb["default"]["P"],
                        **{f"{k}_{n}": sb[n][k] for n in sb for k in ("sigma_b",
                                                                      "sigma_b_ci95")}}}


def compare_stretch(fast: dict, default: dict) -> dict:
    """The fast stretch row against the default one, per P: the mean fracture strains
    (every realisation fractures within the pull) and the relative difference of the
    means with its 95% interval from the per-seed differences, the verdict of
    ``nanogel readings`` (inside +-5%: passes) and how many seeds fractured at the same
    record strain."""
    from nanogel_jax.experiments.validation import _relative_difference, fracture_verdict

    out = {}
    for P, ref in default["fracture_strain"].items():
        f, r = (np.asarray(x, float) for x in (fast["fracture_strain"][P], ref))
        rel, ci, n = _relative_difference(f, r)
        out[P] = {"eps_b_fast": float(np.nanmean(f)), "eps_b_default": float(np.nanmean(r)),
                  "relative_difference": rel, "ci95": list(ci), "n_paired": n,
                  "verdict": fracture_verdict(ci),
                  "same_record": int(np.sum(np.abs(f - r) < 1e-3))}  # half a record
    return out


def pooled_stretch(rows: dict) -> dict:
    """Per fast preset, :func:`compare_stretch` over the seed blocks (``STRETCH_BLOCKS``)
    that both it and the default have run, with the blocks pooled."""
    out = {}
    for name in FAST_PRESETS:
        blocks = [b for b in STRETCH_BLOCKS
                  if f"stretch{_preset(name)}{b}" in rows and f"stretch{b}" in rows]
        if not blocks:
            continue
        fast, ref = ({"fracture_strain": {P: sum((rows[f"stretch{p}{b}"]["fracture_strain"][P]
                                                  for b in blocks), [])
                                          for P in rows[f"stretch{blocks[0]}"]["fracture_strain"]}}
                     for p in (_preset(name), ""))
        out[name] = {"blocks": [b.lstrip("-") or "seeds0-7" for b in blocks],
                     **compare_stretch(fast, ref)}
    return out


def run(design: str, work: Path, resume: bool, warm: bool = False) -> dict:
    command, argv = DESIGNS[design]
    folder = work / design
    wall_file = folder / "wall.json"
    earlier = json.loads(wall_file.read_text()) if resume and wall_file.exists() else {}
    before = earlier.get("wall_s", 0)
    t0 = time.perf_counter()
    status = main([command, *argv, "--out", str(folder), *(["--resume"] if resume else
                                                            ["--overwrite"])])
    session = time.perf_counter() - t0
    warm_s = None
    if warm and not status:
        import jax

        from nanogel_jax import cache

        cache.clear()  # the next command starts as a new process does
        jax.clear_caches()
        t1 = time.perf_counter()
        status = main([command, *argv, "--out", str(folder), "--overwrite"])
        warm_s = time.perf_counter() - t1
    wall = before + session
    # the load of the longest session (a resumed, finished design adds seconds only)
    load = list(os.getloadavg())
    if earlier.get("longest_session_s", 0) > session:
        session, load = earlier["longest_session_s"], earlier["load_average"]
    wall_file.write_text(json.dumps({"wall_s": wall, "longest_session_s": session,
                                     "load_average": load}))
    if status:
        raise SystemExit(status)
    result = json.loads((folder / "result.json").read_text())
    row = {"design": design, "command": " ".join(["nanogel", command, *argv]),
           "wall_s": wall, "wall_min": wall / 60, "load_average": load,
           "sample_steps": _sample_steps(command, folder, result)}
    if warm_s is not None:
        row["wall_warm_s"], row["wall_warm_min"] = warm_s, warm_s / 60
    if command == "weibull":
        row["p_break"] = {P: e["p_break"] for P, e in result["per_P"].items()}
        row["sigma"] = result["sigma"]
        row["horizon_steps"] = result["horizon_steps"]
        row["preset"] = result.get("preset", {}).get("name", "default")
        row["dt"] = result["params"]["dt"]
        if design != "constant-stress" and (work / "constant-stress"
                                            / "result.json").exists():
            row["against_default"] = compare_constant_stress(
                folder, work / "constant-stress",
                same_networks=not design.endswith("-prepared"))
    else:
        row["fracture_strain"] = {P: e["fracture_strain"] for P, e in result["per_P"].items()}
    row["sample_steps_per_s"] = row["sample_steps"]["executed"] / wall
    return row


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("design", choices=sorted(DESIGNS))
    ap.add_argument("--work", default=str(Path(__file__).parent / "runs"))
    ap.add_argument("--resume", action="store_true", help="continue an interrupted design")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "designs.json"))
    ap.add_argument("--warm", action="store_true",
                    help="run the design twice over a fresh persistent compilation cache "
                    "and time the second too (see the module docstring)")
    args = ap.parse_args(argv)
    if args.warm:
        if args.resume:
            ap.error("--warm runs the design afresh twice; it excludes --resume")
        import tempfile

        import jax

        jax.config.update("jax_compilation_cache_dir", tempfile.mkdtemp(prefix="designs-xla-"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
    row = run(args.design, Path(args.work), args.resume, args.warm)
    out = Path(args.out)
    data = json.loads(out.read_text()) if out.exists() else {"rows": {}}
    stretch = stretch_design(args.design)
    stretch_preset = stretch is not None and stretch[0] != "default"
    if stretch_preset and f"stretch{stretch[1]}" in data["rows"]:
        row["against_default"] = compare_stretch(row, data["rows"][f"stretch{stretch[1]}"])
    row["machine"] = machine()  # per row: rows of one file may come from different hosts
    data["machine"] = row["machine"]  # the host of the last row written
    # a --warm row apart: its wall_s is the run that wrote the cache
    data["rows"][args.design + ("-warm" if args.warm else "")] = row
    if stretch is not None:
        data["stretch_validation"] = pooled_stretch(data["rows"])
    out.write_text(json.dumps(data, indent=2))
    print("| design | wall (min) | warm (min) | executed sample-steps | sample-steps/s | load |")
    print("|---|---|---|---|---|---|")
    for name, r in data["rows"].items():
        warm = f"{r['wall_warm_min']:.1f}" if "wall_warm_min" in r else "-"
        print(f"| {name} | {r['wall_min']:.1f} | {warm} | "
              f"{r['sample_steps']['executed']:.3g} | {r['sample_steps_per_s']:.0f} | "
              f"{r['load_average'][0]:.1f} |")
    c = row.get("against_default")
    if c and stretch_preset:
        pooled = data["stretch_validation"][stretch[0]]
        for P, e in [*c.items(), *((f"{P} pooled ({', '.join(pooled['blocks'])})", e)
                                   for P, e in pooled.items() if P != "blocks")]:
            print(f"P = {P}: eps_b fast {e['eps_b_fast']:.4f}, default "
                  f"{e['eps_b_default']:.4f}: {100 * e['relative_difference']:+.1f}% "
                  f"[{100 * e['ci95'][0]:+.1f}%, {100 * e['ci95'][1]:+.1f}%] {e['verdict']}; "
                  f"{e['same_record']} of {e['n_paired']} seeds at the same record")
    elif c:
        print(f"fast p_b inside the default's 95% binomial interval at {c['inside']} of "
              f"{c['n_points']} points; broken {c['broken_fast']} fast, "
              f"{c['broken_default']} default")
        m = c["members"]
        print(f"members: the same prepared network in {m['same_network']} of {m['n']}, "
              f"outcome differs in {m['outcome_differs']} of {m['n']}; fracture "
              f"time fast minus default {m['fracture_time_difference_tau']['mean']:+.2f} "
              f"(sd {m['fracture_time_difference_tau']['sd']:.2f}) tau, checks every "
              f"{m['check_tau'][0]:g} / {m['check_tau'][1]:g} tau")
        sb = c["sigma_b"]
        for i, P in enumerate(sb["P"]):
            print(f"  P = {P:g}: sigma_b fast {sb['sigma_b_fast'][i]} "
                  f"{sb['sigma_b_ci95_fast'][i]}, default {sb['sigma_b_default'][i]} "
                  f"{sb['sigma_b_ci95_default'][i]}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
