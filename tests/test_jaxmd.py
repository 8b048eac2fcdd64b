"""jax-md's spaces and neighbour lists are loaded without the rest of jax-md
(nanogel_jax/jaxmd.py), and a later ``import jax_md`` is jax-md whole, sharing them."""

import numpy as np


def test_a_model_loads_only_the_parts_of_jax_md_it_uses(fresh_python):
    done = fresh_python(
        "import sys\n"
        "import nanogel_jax as ng\n"
        "model = ng.make_model(2, 3)\n"
        "ng.init_state(model, 0)\n"
        "print(sorted(m for m in sys.modules if m.startswith('jax_md')))\n"
        "from nanogel_jax import jaxmd\n"
        "import jax_md\n"
        "print(jax_md.space is jaxmd.space, jax_md.partition is jaxmd.partition,\n"
        "      callable(jax_md.energy.soft_sphere_pair), 'jax_md.rigid_body' in sys.modules)\n")
    loaded, whole = done.stdout.strip().splitlines()[-2:]
    assert loaded == str(["jax_md.dataclasses", "jax_md.partition", "jax_md.space",
                          "jax_md.util"]), loaded
    assert whole == "True True True True"


def test_jax_md_imported_first_is_used_as_it_is(fresh_python):
    done = fresh_python(
        "import jax_md\n"
        "from nanogel_jax import jaxmd\n"
        "print(jaxmd.space is jax_md.space, jaxmd.partition is jax_md.partition)\n")
    assert done.stdout.split()[-2:] == ["True", "True"]


def test_float64_runs_raise_no_warning_from_jax_md_neighbour_lists(x64):
    """Under float64 jax-md's dense neighbour list scatters int64 indices into its int32
    buffer when allocated and when updated (a FutureWarning of jax, which the score
    estimate's trace of the refresh reaches); neither may warn."""
    import warnings

    import jax.numpy as jnp

    import nanogel_jax as ng
    from nanogel_jax.gradients import ensemble_sensitivities

    model = ng.make_model(2, 3, loading="velocity")
    params = ng.Params(P=0.8, speed=1e-2).astype(jnp.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        states = ng.stack_states([ng.init_state(model, s, jnp.float64) for s in (0, 1)])
        sens = ensemble_sensitivities(model, states, params, wrt=("kT",), n_steps=40,
                                      record_every=20, observables=("stress",))
    assert np.all(np.isfinite(np.asarray(sens["grad"]["stress"]["kT"])))
