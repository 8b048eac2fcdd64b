"""What is built from a model is cached by the model's value (``nanogel_jax.cache``)."""

import dataclasses

import numpy as np
import pytest
from jax import monitoring

import nanogel_jax as ng
from nanogel_jax import cache, ensemble, simulate
from nanogel_jax.presets import preparation_model
from nanogel_jax.scenes.prepare import unloaded

_COMPILES = [0]


def _count(event, duration, **kwargs):
    if event == "/jax/core/compile/backend_compile_duration":
        _COMPILES[0] += 1


monitoring.register_event_duration_secs_listener(_count)


def _programs(model, params=None, seed=0):
    """XLA compilations and chunk traces of a short run of ``model``, and its result."""
    compiles, traces = _COMPILES[0], simulate.trace_count()
    state, tr = ng.run(model, ng.init_state(model, seed), params or ng.Params(stress=0.05),
                       20, record_every=10, observables=("stress",))
    return _COMPILES[0] - compiles, simulate.trace_count() - traces, tr.records["stress"]


def test_equal_models_share_one_compiled_chunk():
    first = ng.make_model(2, 4, loading="stress")
    _, traced, stress = _programs(first)
    assert traced == 1
    # built again with the same arguments: another object, the same value
    again = ng.make_model(2, 4, loading="stress")
    assert again is not first
    compiles, traced, stress_again = _programs(again, ng.Params(stress=0.05))
    assert (compiles, traced) == (0, 0)
    np.testing.assert_array_equal(stress, stress_again)
    assert again.neighbor_fn is first.neighbor_fn  # static data of the state's list


def test_another_switch_compiles_its_own_chunk_and_replace_back_hits():
    base = ng.make_model(2, 4, loading="stress", kinetics=False)
    _programs(base)
    other = base.replace(excluded_volume=True)
    compiles, traced, _ = _programs(other)
    assert traced == 1 and compiles >= 1
    back = other.replace(excluded_volume=False)
    assert cache.model_key(back) == cache.model_key(base)
    assert _programs(back)[:2] == (0, 0)


def test_derived_models_are_one_object_per_value():
    a = ng.make_model(2, 4, loading="velocity", integrator="euler")
    b = ng.make_model(2, 4, loading="velocity", integrator="euler")
    assert unloaded(a) is unloaded(b)
    assert unloaded(a).loading == "free" and unloaded(a).chemistry == "any"
    assert preparation_model(a) is preparation_model(b)
    assert preparation_model(a).integrator == "rk4"


def test_key_is_the_value_of_every_field_arrays_included():
    model = ng.make_model(2, 4)
    assert cache.model_key(model) != cache.model_key(ng.make_model(2, 4, skin=0.3))
    assert cache.model_key(model) != cache.model_key(ng.make_model(2, 4, r_cut=2.1))
    moved = dataclasses.replace(model.topology,
                                positions0=model.topology.positions0 + 1e-3)
    assert cache.model_key(model) != cache.model_key(model.replace(topology=moved))


def test_namespaces_do_not_collide_and_the_size_is_bounded(monkeypatch):
    model = ng.make_model(2, 4)
    assert cache.cached(model, "test.a", 1, lambda: "a") == "a"
    assert cache.cached(model, "test.b", 1, lambda: "b") == "b"
    assert cache.cached(model, "test.a", 1, lambda: "rebuilt") == "a"
    monkeypatch.setattr(cache, "MAX_ENTRIES", 2)
    for k in range(3):
        cache.cached(model, "test.bound", k, lambda k=k: k)
    assert cache.cached(model, "test.bound", 0, lambda: "rebuilt") == "rebuilt"
    cache.clear()
    assert cache.cached(model, "test.a", 1, lambda: "rebuilt") == "rebuilt"


@pytest.mark.slow
def test_nothing_is_written_into_the_model():
    model = ng.make_model(2, 4, loading="stress", integrator="euler")
    fields = set(vars(model)), set(vars(model.topology))
    params = ng.Params(stress=0.05)
    prep = preparation_model(model)
    state = ng.prepare(prep, ng.init_state(prep, 0), params, n_equilibrate=10)
    ng.run(model, state, params, 20, record_every=10, observables=("stress",),
           stop="fractured")
    ensemble.estimate_memory(model, params, 20, 10, ("stress",))
    for m in {prep, unloaded(prep), model}:
        assert (set(vars(m)), set(vars(m.topology))) == fields


def test_the_console_script_keeps_compiled_programs_across_commands(fresh_python, tmp_path):
    """``nanogel`` points JAX's persistent compilation cache at the user's cache
    directory (what a new process of the same scene reads back), unless told otherwise."""
    from nanogel_jax.cli import COMPILATION_CACHE, use_compilation_cache

    env = {}
    assert use_compilation_cache(env) == str(COMPILATION_CACHE)
    assert env == {"JAX_COMPILATION_CACHE_DIR": str(COMPILATION_CACHE),
                   "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    assert COMPILATION_CACHE.parts[-2:] == ("nanogel_jax", "xla")
    mine = {"JAX_COMPILATION_CACHE_DIR": str(tmp_path),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "2"}
    assert use_compilation_cache(mine) == str(tmp_path)  # one's own settings are kept
    assert mine["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "2"
    off = {"NANOGEL_COMPILATION_CACHE": "off"}
    assert use_compilation_cache(off) is None and "JAX_COMPILATION_CACHE_DIR" not in off
    # JAX takes the directory from the environment when it is imported after the call
    done = fresh_python(
        "import os\n"
        "for k in ('JAX_COMPILATION_CACHE_DIR', 'JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS'):\n"
        "    os.environ.pop(k, None)\n"
        f"os.environ['XDG_CACHE_HOME'] = {str(tmp_path)!r}\n"
        "from nanogel_jax import cli; cli.use_compilation_cache(); import jax\n"
        "print(jax.config.jax_compilation_cache_dir)\n"
        "print(jax.config.jax_persistent_cache_min_compile_time_secs)")
    assert done.stdout.split() == [str(tmp_path / "nanogel_jax" / "xla"), "0.0"]
