"""Readings of the units: intra is the identity, bond follows kappa_inter / kappa."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax import units

PAIRS = [(units.speed_to_model, units.speed_from_model),
         (units.stress_to_model, units.stress_from_model),
         (units.time_to_model, units.time_from_model)]
FUNCTIONS = [f for pair in PAIRS for f in pair]


@pytest.mark.parametrize("reading", units.UNITS)
@pytest.mark.parametrize("to_model, from_model", PAIRS)
def test_round_trips_in_float64(x64, reading, to_model, from_model):
    params = ng.Params(kappa_inter=0.3, kappa=1.7)
    x = jnp.asarray([1e-4, 2e-3, 0.07, 1.0, 12.5], jnp.float64)
    for there_and_back in (from_model(to_model(x, reading, params), reading, params),
                           to_model(from_model(x, reading, params), reading, params)):
        assert there_and_back.dtype == jnp.float64
        np.testing.assert_allclose(there_and_back, x, rtol=1e-15, atol=0)


@pytest.mark.parametrize("convert", FUNCTIONS)
def test_intra_is_the_identity(convert):
    params = ng.Params(kappa_inter=0.3)
    for x in (2e-3, np.array([0.1, 0.2]), jnp.asarray([0.1, 0.2])):
        assert convert(x, "intra", params) is x
    assert units.factors("intra", params) == {"speed": 1.0, "stress": 1.0, "time": 1.0}


def test_bond_factors_follow_kappa_inter_over_kappa():
    r = 1.0 / 6.0
    default = ng.Params()
    assert units.speed_to_model(1e-3, "bond", default) == 1e-3 * r
    assert units.stress_to_model(0.6, "bond", default) == 0.6 * r
    assert units.time_to_model(2.0, "bond", default) == 2.0 / r
    changed = ng.Params(kappa=2.0, kappa_inter=0.5)  # r = 1/4
    assert units.speed_to_model(1.0, "bond", changed) == 0.25
    assert units.stress_from_model(1.0, "bond", changed) == 4.0
    assert units.time_from_model(8.0, "bond", changed) == 2.0
    assert units.factors("bond", changed) == {"speed": 0.25, "stress": 0.25, "time": 4.0}


def test_bond_conversion_differentiates_through_kappa_inter():
    """d(V r)/d kappa_inter = V / kappa: the factor is traced, not a constant 6."""
    grad = jax.grad(lambda k: units.speed_to_model(3.0, "bond", ng.Params(kappa_inter=k)))
    assert float(grad(0.2)) == pytest.approx(3.0)


def test_labels():
    assert units.labels("intra") == {"speed": "d/tau", "stress": "kappa", "time": "tau"}
    assert units.labels("bond") == {"speed": "d/tau_bond", "stress": "kappa_bond",
                                    "time": "tau_bond"}
    assert units.labels("bond", tex=True)["stress"] == r"$\kappa_{bond}$"


@pytest.mark.parametrize("call", [*[lambda f=f: f(1.0, "kappa", ng.Params()) for f in FUNCTIONS],
                                  lambda: units.labels("kappa"),
                                  lambda: units.factors("kappa", ng.Params()),
                                  lambda: units.validate_units("kappa")])
def test_invalid_reading_names_units_and_the_readings(call):
    with pytest.raises(ValueError, match=r"units must be one of \('intra', 'bond'\)"):
        call()


def test_bond_reading_needs_positive_kappa_inter():
    with pytest.raises(ValueError, match="kappa_inter"):
        units.speed_to_model(1.0, "bond", ng.Params(kappa_inter=0.0))
    assert units.speed_to_model(1.0, "intra", ng.Params(kappa_inter=0.0)) == 1.0
