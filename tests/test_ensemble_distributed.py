"""Ensembles over devices and processes, each in fresh subprocesses.

* 4 host devices (``XLA_FLAGS=--xla_force_host_platform_device_count=4``): the runner
  shards a batch of 8 over them without any change to the call, and each device's two
  members are bit-identical to an unsharded run of those two;
* two processes on 127.0.0.1 under ``jax.distributed.initialize`` (gloo collectives):
  each runs half the members, process 0 writes the gathered results, and each half is
  bit-identical to one process running that half with the same batch.
"""

import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import ensemble

pytestmark = pytest.mark.slow

SCENE = """
import numpy as np
import nanogel_jax as ng
from nanogel_jax import ensemble
model = ng.make_model(3, 5, loading="stress")
params = ng.Params(stress=0.5)
KW = dict(record_every=50, observables=("strain", "n_total"), n_equilibrate=20,
          compact_every=600)
"""


def _python(code, env=None, **popen):
    env = dict(os.environ, **(env or {}))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            **popen)


def _finish(proc, timeout=900):
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out
    return out


def test_batch_sharded_over_four_devices_matches_unsharded_groups():
    code = SCENE + """
import jax
from nanogel_jax import distributed
assert jax.local_device_count() == 4
sharded = ensemble.run_ensemble(model, params, 600, seeds=range(8), batch_size=8, **KW)
assert len(distributed.batch_sharding().device_set) == 4
assert sharded.batch_size == 8 and np.any(sharded.stop_step >= 0)
who = ensemble.members(range(8))
for k in range(4):  # device k holds members 2k, 2k+1
    ref = ensemble._run_chunk(
        model, params, who.take(np.arange(2 * k, 2 * k + 2)), n_steps=600,
        record_every=50, names=KW["observables"], stop="fractured", n_equilibrate=20,
        notch=None, compact_every=600, dtype=None, sharding=None)
    np.testing.assert_array_equal(ref["stop_step"], sharded.stop_step[2 * k:2 * k + 2])
    for name in KW["observables"]:
        np.testing.assert_array_equal(ref["records"][name],
                                      sharded.records[name][2 * k:2 * k + 2])
print("SHARDED-OK")
"""
    out = _finish(_python(code, {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}))
    assert "SHARDED-OK" in out


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_match_one_process_per_share(tmp_path):
    port = _free_port()
    code = """
import sys
import jax
jax.config.update("jax_cpu_collectives_implementation", "gloo")
jax.distributed.initialize("127.0.0.1:{port}", num_processes=2, process_id={pid})
""" + SCENE + """
r = ensemble.run_ensemble(model, params, 600, seeds=range(8), batch_size=4,
                          out=sys.argv[1], **KW)
assert jax.process_count() == 2 and r.records["strain"].shape[0] == 8
print("PROCESS-OK", jax.process_index())
"""
    procs = [subprocess.Popen([sys.executable, "-c", textwrap.dedent(
        code.format(port=port, pid=pid)), str(tmp_path / "run")], stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True) for pid in (0, 1)]
    for pid, p in enumerate(procs):
        assert f"PROCESS-OK {pid}" in _finish(p)
    parts = sorted(x.name for x in (tmp_path / "run" / "parts").iterdir())
    assert parts == ["p0-chunk00000.npz", "p1-chunk00000.npz"]
    model = ng.make_model(3, 5, loading="stress")
    params = ng.Params(stress=0.5)
    with np.load(tmp_path / "run" / "ensemble.npz") as saved:
        gathered = {k: saved[k] for k in saved.files}
    np.testing.assert_array_equal(gathered["seeds"], np.arange(8))
    for p in (0, 1):  # one process, the same share and batch
        one = ensemble.run_ensemble(model, params, 600, seeds=range(4 * p, 4 * p + 4),
                                    batch_size=4, record_every=50,
                                    observables=("strain", "n_total"), n_equilibrate=20,
                                    compact_every=600)
        share = slice(4 * p, 4 * p + 4)
        np.testing.assert_array_equal(one.stop_step, gathered["stop_step"][share])
        for name in ("strain", "n_total"):
            np.testing.assert_array_equal(one.records[name],
                                          gathered[f"record_{name}"][share])
