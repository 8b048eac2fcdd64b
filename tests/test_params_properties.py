"""Property-based tests (hypothesis) of what a user may pass as a parameter: every value
inside a field's allowed range is accepted, every value outside it (and every
non-finite one) is refused with a ValueError naming the field and the range; the units
readings convert there and back."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanogel_jax import units
from nanogel_jax.params import RANGES, Params, describe_range, validate

FIELDS = sorted(RANGES)


def _inside(name):
    lo, hi, lo_in, hi_in = RANGES[name]
    return st.floats(min_value=None if math.isinf(lo) else lo,
                     max_value=None if math.isinf(hi) else hi,
                     exclude_min=not lo_in and math.isfinite(lo),
                     exclude_max=not hi_in and math.isfinite(hi),
                     allow_nan=False, allow_infinity=False)


def _outside(name):
    lo, hi, lo_in, hi_in = RANGES[name]
    parts = [st.sampled_from([math.nan, math.inf, -math.inf])]
    if math.isfinite(lo):
        parts.append(st.floats(max_value=lo, exclude_max=lo_in, allow_nan=False,
                               allow_infinity=False))
    if math.isfinite(hi):
        parts.append(st.floats(min_value=hi, exclude_min=hi_in, allow_nan=False,
                               allow_infinity=False))
    return st.one_of(parts)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), name=st.sampled_from(FIELDS))
def test_every_value_inside_the_range_is_accepted(data, name):
    value = data.draw(_inside(name), label=name)
    assert validate(Params().replace(**{name: value})) is not None


@settings(max_examples=300, deadline=None)
@given(data=st.data(), name=st.sampled_from(FIELDS))
def test_every_value_outside_the_range_is_refused_by_name(data, name):
    value = data.draw(_outside(name), label=name)
    with pytest.raises(ValueError) as exc:
        validate(Params().replace(**{name: value}))
    message = str(exc.value)
    assert f"parameter {name} = " in message
    assert describe_range(*RANGES[name]) in message


@settings(max_examples=100, deadline=None)
@given(name=st.sampled_from(FIELDS), value=st.one_of(st.text(max_size=5), st.none(),
                                                      st.lists(st.floats(), min_size=2,
                                                               max_size=3)))
def test_a_value_that_is_no_real_scalar_is_a_type_error_naming_the_field(name, value):
    with pytest.raises(TypeError, match=f"parameter {name} must be a"):
        validate(Params().replace(**{name: value}))


@settings(max_examples=200, deadline=None)
@given(quantity=st.sampled_from(["speed", "stress", "time"]),
       reading=st.sampled_from(units.UNITS),
       value=st.floats(min_value=1e-12, max_value=1e12),
       kappa_inter=st.floats(min_value=1e-3, max_value=1e3))
def test_units_convert_there_and_back(quantity, reading, value, kappa_inter):
    """to_model(from_model(x)) = x in either reading; `intra` is the identity and `bond`
    scales speeds and stresses by kappa_inter / kappa and times by its inverse."""
    p = Params(kappa_inter=kappa_inter)
    model_value = units.to_model(quantity, value, reading, p)
    assert units.from_model(quantity, model_value, reading, p) == pytest.approx(value,
                                                                                rel=1e-12)
    r = kappa_inter / p.kappa
    expected = value if reading == "intra" else value * (1 / r if quantity == "time" else r)
    assert model_value == pytest.approx(expected, rel=1e-12)


def test_params_take_defaults_and_order_from_the_parameter_table():
    """parameters.py (read by the command line without JAX) is the one home of the
    defaults and ranges: Params has exactly its fields, in its order, with its defaults."""
    import dataclasses

    from nanogel_jax import parameters

    fields = dataclasses.fields(Params)
    assert tuple(f.name for f in fields) == parameters.NAMES
    assert {f.name: f.default for f in fields} == parameters.DEFAULTS
    assert RANGES is parameters.RANGES
