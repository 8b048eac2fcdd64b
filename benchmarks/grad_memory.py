"""Peak memory of the reverse-mode gradient of a long run, with and without checkpointing.

For each horizon the gradient d(final energy)/d(kappa_inter, mobility) of a 5x10 sample
(RK4, bonds frozen: kinetics off, so the cost is the dynamics alone) is compiled and
XLA's ``memory_analysis()`` reports the temporary buffers it needs (compile only: the
un-checkpointed 1e5-step gradient would need tens of GB). With ``--execute`` the
checkpointed 1e5-step gradient is also run in a subprocess and its peak resident memory
read from ``resource.getrusage``. Writes ``benchmarks/results/grad_memory.json``.

    python benchmarks/grad_memory.py [--execute]
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import resource, sys, time
import jax, numpy as np
import nanogel_jax as ng
from nanogel_jax.gradients import value_and_grad
model = ng.make_model(5, 10, kinetics=False)
state = ng.init_state(model, 0)
n = int(sys.argv[1])
t = time.perf_counter()
v, g, _ = value_and_grad(model, state, ng.Params(), lambda r: r["energy"][-1],
                         wrt=("kappa_inter", "mobility"), n_steps=n)
print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
      float(v), float(g["kappa_inter"]))
"""


def analyse(n_steps: int, checkpoint_every):
    import jax

    import nanogel_jax as ng
    from nanogel_jax.gradients.rollout import rollout

    model = ng.make_model(5, 10, kinetics=False)
    state = ng.init_state(model, 0)
    step = ng.make_step(model)  # no kinetics: the deterministic dynamics

    def loss(theta, st, params):
        p = params.replace(**theta)
        _, recs = rollout(model, step, st, p, n_steps, observables=("energy",),
                          checkpoint_every=checkpoint_every)
        return recs["energy"][-1]

    theta = {"kappa_inter": jax.numpy.float32(1 / 6), "mobility": jax.numpy.float32(1.0)}
    t = time.perf_counter()
    compiled = jax.jit(jax.grad(loss)).lower(theta, state, ng.Params()).compile()
    mem = compiled.memory_analysis()
    return {"n_steps": n_steps, "checkpoint_every": checkpoint_every,
            "temp_bytes": int(mem.temp_size_in_bytes),
            "argument_bytes": int(mem.argument_size_in_bytes),
            "compile_s": round(time.perf_counter() - t, 1)}


def main() -> None:
    from nanogel_jax.driver import auto_checkpoint_every

    rows = []
    for n in (1_000, 10_000, 100_000):
        for ck in (None, auto_checkpoint_every(n, n)):
            row = analyse(n, ck)
            rows.append(row)
            print(row, flush=True)
    result = {"sample": "5x10, RK4, float32, kinetics off", "observable": "final energy",
              "wrt": ["kappa_inter", "mobility"], "machine": platform.processor() or
              platform.machine(), "analysis": rows}
    if "--execute" in sys.argv:
        out = subprocess.run([sys.executable, "-c", CHILD, "100000"], capture_output=True,
                             text=True, check=True).stdout.split()
        result["executed_100000_checkpointed"] = {"wall_s": float(out[0]),
                                                   "peak_rss_bytes": int(out[1])}
        print(result["executed_100000_checkpointed"])
    path = Path(__file__).parent / "results" / "grad_memory.json"
    path.write_text(json.dumps(result, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
