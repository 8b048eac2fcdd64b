"""gLSM bad input (raised before compiling) and failures inside the compiled loop."""

import argparse
import json

import jax
import numpy as np
import pytest

from nanogel_jax.glsm import cli, scenes
from nanogel_jax.glsm.dynamics import (
    INVERTED,
    GelSimulationError,
    initial_state,
    make_simulator,
    simulate,
)
from nanogel_jax.glsm.geometry import reference_geometry
from nanogel_jax.glsm.params import GelParams, validate

P = GelParams()


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("c0", -1.0, ["c0", "(0, inf)"]),
        ("c0_star", -0.5, ["c0_star", "[0, inf)"]),
        ("K", -4.0, ["K", "[0, inf)"]),
        ("tau_R", 0.0, ["tau_R", "(0, inf)"]),
        ("tau_R", -1e-3, ["tau_R", "(0, inf)"]),
        ("dt", 0.0, ["dt", "(0, inf)"]),
        ("dt", -0.1, ["dt", "(0, inf)"]),
        ("rho0", float("nan"), ["rho0"]),
        ("lambda_perp", 0.0, ["lambda_perp"]),
        ("load", float("inf"), ["load"]),
    ],
)
def test_bad_parameters_raise_before_compiling(field, value, words):
    before = make_simulator.cache_info().misses
    with pytest.raises(ValueError) as info:
        scenes.creep("element", "shear", P.replace(**{field: value}))
    for w in words:
        assert w in str(info.value)
    assert make_simulator.cache_info().misses == before  # nothing was built or compiled


@pytest.mark.parametrize("value", ["1.0", None, np.ones(2), True])
def test_non_numeric_parameter_is_a_type_error(value):
    with pytest.raises(TypeError, match="c0"):
        validate(P.replace(c0=value))


def test_bad_shapes_and_choices():
    with pytest.raises(ValueError, match="X"):
        reference_geometry(np.zeros((3, 3)), [[0, 1, 2]])
    with pytest.raises(TypeError, match="elements"):
        reference_geometry(scenes.TRIANGLE_X, [[0.0, 1.0, 2.0]])
    with pytest.raises(ValueError, match="non-positive area"):
        reference_geometry(scenes.TRIANGLE_X, [[0, 2, 1]])
    b = scenes.body("element", "held")
    with pytest.raises(ValueError, match="x0"):
        initial_state(b, P, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="energy form"):
        scenes.relaxation("shear", form="linear")
    with pytest.raises(ValueError, match="integrator"):
        scenes.relaxation("shear", integrator="leapfrog")
    with pytest.raises(ValueError, match="mode"):
        scenes.creep("element", "twist")
    with pytest.raises(ValueError, match="n_steps"):
        simulate(b, scenes.Loading("none"), P, 0)


def test_dt_above_stable_limit_reports_non_finite_step():
    # held strain: only the memory evolves; RK4 is unstable for dt > 2.785 tau_R
    p = P.replace(dt=4.0 * P.tau_R)
    with pytest.raises(GelSimulationError) as info:
        scenes.relaxation("shear", p, t_end=400.0, n_records=100)
    message = str(info.value)
    assert "non-finite" in message and "memory theta" in message
    assert "at step" in message and "rk4" in message


def test_unstable_dynamics_stops_with_report_not_garbage():
    # free element dynamics with dt far above the stable limit of RK4 (benchmark)
    p = P.replace(dt=2.0, tau_R=100.0)
    b, load = scenes.body("element", "bulk"), scenes.loading("element", "bulk")
    run = simulate(b, load, p, 2000, 20, check=False)
    code, step = int(run.status.code), int(run.status.step)
    assert code != 0 and 0 < step <= 2000
    # the state froze at the last good step: every record is finite
    assert np.all(np.isfinite(np.asarray(run.states.x)))
    with pytest.raises(GelSimulationError, match=f"at step {step}"):
        simulate(b, load, p, 2000, 20)


def test_inversion_is_detected_and_named():
    # the log J barrier keeps a resolved run from inverting under a crushing load ...
    b, load = scenes.body("element", "bulk"), scenes.loading("element", "bulk")
    p = P.replace(load=-1000.0, tau_R=100.0, dt=1e-3)
    assert int(simulate(b, load, p, 2000, 20, check=False).status.code) == 0
    # ... but a coarse explicit Euler step jumps across J = 0
    p = p.replace(dt=1e-2)
    run = simulate(b, load, p, 2000, 20, integrator="euler", check=False)
    assert int(run.status.code) == INVERTED and int(run.status.element) == 0
    with pytest.raises(GelSimulationError, match=r"at step \d+ .*element 0 inverted \(J <= 0\)"):
        simulate(b, load, p, 2000, 20, integrator="euler")


def test_status_under_vmap_is_per_member():
    b, load = scenes.body("element", "bulk"), scenes.loading("element", "bulk")
    run = make_simulator(b, load, "stress_free", "rk4", 10, 10)
    params = jax.tree_util.tree_map(lambda a: np.full(2, a, np.float32), P.replace(tau_R=100.0))
    params = params.replace(dt=np.array([1e-3, 2.0], np.float32))
    y0 = initial_state(b, P)
    _, status = jax.vmap(run, in_axes=(0, None))(params, y0)
    assert int(status.code[0]) == 0 and int(status.code[1]) != 0


def _parser():
    parser = argparse.ArgumentParser(prog="nanogel")
    cli.register(parser.add_subparsers(dest="command_name"))
    return parser


def test_cli_help_shows_every_parameter_default(capsys):
    with pytest.raises(SystemExit):
        _parser().parse_args(["glsm-hexagon", "--help"])
    text = capsys.readouterr().out
    for option in ["--c0 ", "--c0-star", "--K ", "--tau-R", "--lambda-perp", "--rho0",
                   "--load", "--dt", "--energy-form", "--integrator", "--out"]:
        assert option in text
    assert "(default: 0.1)" in text and "(default: stress_free)" in text


@pytest.mark.parametrize("command, png", [("glsm-relax", "force.png"),
                                          ("glsm-creep", "strain.png"),
                                          ("glsm-hexagon", "strain.png")])
def test_cli_writes_result_and_plot(tmp_path, command, png):
    out = tmp_path / command
    args = _parser().parse_args([command, "--mode", "bulk", "--t-end", "2", "--n-records",
                                 "20", "--out", str(out)])
    assert args.func(args) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["energy_form"] == "stress_free" and result["command"] == command
    assert result["params"]["K"] == 400.0
    assert len(result["t_over_tau_R"]) == 21
    assert (out / png).stat().st_size > 0


def test_the_option_table_names_the_integrators_the_dynamics_has():
    """glsm/options.py (read by the command line without JAX) lists exactly the
    project's integrators and verlet, and GelParams takes its defaults from it."""
    import dataclasses

    from nanogel_jax import integrators
    from nanogel_jax.glsm import options

    assert options.INTEGRATOR_NAMES == (*sorted(integrators.INTEGRATORS), "verlet")
    assert {f.name: f.default for f in dataclasses.fields(GelParams)} == options.DEFAULTS
