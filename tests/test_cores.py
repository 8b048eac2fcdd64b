"""The CPU layout of one device per core (``nanogel_jax.cores``), and a
batch run over several devices without being asked (``simulate.spread``)."""

import os
import subprocess
import sys
import textwrap

import pytest

from nanogel_jax import cores

LAYOUT_VARIABLES = ("JAX_NUM_CPU_DEVICES", "XLA_FLAGS", cores.SWITCH)


@pytest.mark.parametrize("by_hand", [{"JAX_NUM_CPU_DEVICES": "1"},
                                     {"XLA_FLAGS": "--xla_force_host_platform_device_count=3"},
                                     {cores.SWITCH: "off"}])
def test_a_layout_chosen_by_hand_or_switched_off_is_left_alone(by_hand):
    environ = dict(by_hand)
    assert cores.use_cpu_cores(environ=environ) is None
    assert environ == by_hand


@pytest.mark.parametrize("bad", ["zero", "0", "-2", "1.5"])
def test_a_bad_switch_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match=cores.SWITCH):
        cores.use_cpu_cores(environ={cores.SWITCH: bad})


@pytest.mark.parametrize("bad", [0, -1, 2.0, True])
def test_a_bad_core_count_is_refused(bad):
    with pytest.raises(ValueError, match="cores must be an integer >= 1"):
        cores.use_cpu_cores(bad, environ={})


def test_too_late_once_the_backend_has_started():
    import jax

    jax.devices()  # the backend of this test process is running
    environ = {}
    with pytest.warns(RuntimeWarning, match="backend has started already"):
        assert cores.use_cpu_cores(2, environ=environ) is None
    assert environ == {}


def test_a_batch_runs_over_the_devices_with_each_members_numbers_unchanged():
    code = """
    import numpy as np
    import nanogel_jax as ng
    assert ng.use_cpu_cores() == 3
    import jax
    import os
    assert jax.local_device_count() == 3 and os.environ["JAX_NUM_CPU_DEVICES"] == "3"
    model = ng.make_model(2, 3, loading="stress")
    params = ng.Params(stress=0.6)
    alone = [ng.run(model, ng.init_state(model, s), params, 600, record_every=100,
                    observables=("strain",)) for s in range(6)]
    batch = ng.stack_states([ng.init_state(model, s) for s in range(6)])
    for B, used in ((6, 3), (4, 2)):  # the most devices whose number divides B
        out, traj = ng.run(model, jax.tree_util.tree_map(lambda x: x[:B], batch), params,
                           600, record_every=100, observables=("strain",))
        assert len(out.positions.sharding.device_set) == used, (B, used)
        for b, (one, t) in enumerate(alone[:B]):
            np.testing.assert_array_equal(np.asarray(out.positions[b]), one.positions)
            np.testing.assert_array_equal(np.asarray(out.bonds.weight[b]), one.bonds.weight)
            np.testing.assert_array_equal(traj.records["strain"][b], t.records["strain"])
    print("SPREAD-OK")
    """
    env = {k: v for k, v in os.environ.items() if k not in LAYOUT_VARIABLES}
    env[cores.SWITCH] = "3"
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "SPREAD-OK" in out.stdout


def test_the_console_script_sets_the_layout_before_jax_starts(fresh_python):
    done = fresh_python(
        "import os\n"
        f"for k in {LAYOUT_VARIABLES!r}:\n"
        "    os.environ.pop(k, None)\n"
        f"os.environ[{cores.SWITCH!r}] = '2'\n"
        "from nanogel_jax import cli\n"
        "def command():\n"
        "    import jax\n"
        "    print(jax.local_device_count(), jax.default_backend())\n"
        "    return 0\n"
        "cli.main = command\n"
        "cli.entry()\n")
    assert done.stdout.split() == ["2", "cpu"]


def test_nanogel_help_names_the_layout_switch():
    from nanogel_jax.cli import build_parser

    text = build_parser(None).format_help()
    assert f"{cores.SWITCH}=off|N" in text and "NANOGEL_COMPILATION_CACHE=off" in text
