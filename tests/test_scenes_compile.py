"""Scenes compile only what they use: switches are Python ``if`` on static fields."""

import jax
import jax.extend
import jax.numpy as jnp

import nanogel_jax as ng
from nanogel_jax.step import make_step


def _primitives(model):
    params = ng.Params()
    state = ng.init_state(model, 0)
    jaxpr = jax.make_jaxpr(lambda s, p: make_step(model)(s, p, jnp.array(True))[0])(state, params)
    names = []

    def walk(jp):
        for eqn in jp.eqns:
            names.append(eqn.primitive.name)
            for sub in jax.extend.core.jaxprs_in_params(eqn.params):
                walk(sub)

    walk(jaxpr.jaxpr)
    return names, str(jaxpr)


def test_excluded_volume_is_a_static_mask_not_a_traced_branch():
    off, text_off = _primitives(ng.make_model(2, 3, loading="stress"))
    on, text_on = _primitives(ng.make_model(2, 3, loading="stress", excluded_volume=True))
    # on: every occupied slot repels; off: the repulsion is masked to once-bonded pairs
    # (one `and` per force evaluation, 4 per RK4 step, plus one in the stress observable's
    # force if recorded), and nothing else differs
    assert text_off != text_on
    assert off.count("and") - on.count("and") == 4
    assert sorted(set(off)) == sorted(set(on))


def test_reform_off_compiles_no_candidate_refresh_and_free_compiles_no_clamp():
    with_reform, _ = _primitives(ng.make_model(2, 3, loading="velocity"))
    without, _ = _primitives(ng.make_model(2, 3, loading="velocity", reform=False))
    # the candidate refresh (its incident-list sort, the neighbour-list update) is
    # compiled only where bonds may form
    assert "sort" in with_reform and "sort" not in without
    frozen, _ = _primitives(ng.make_model(2, 3, loading="free", kinetics=False))
    assert len(frozen) < len(without)
    assert "cond" not in frozen


def test_a_sweep_compiles_as_much_as_one_point(tmp_path):
    """`nanogel weibull` over 3 P x 3 stresses x 2 seeds compiles the same number of XLA
    programs as over 1 P x 1 stress x 2 seeds: the preparation and the constant-stress
    run compile once per command and batch shape, whatever P, sigma and the seeds (the
    18 realisations of the sweep go through one batch of 2, a finished row taking the
    next waiting realisation)."""
    from jax import monitoring

    from nanogel_jax import cache
    from nanogel_jax.cli import main

    compiles = [0]

    def count(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles[0] += 1

    monitoring.register_event_duration_secs_listener(count)
    base = ["weibull", "--rows", "2", "--cols", "3", "--horizon", "40", "--check-every", "20",
            "--n-equilibrate", "20", "--seeds", "2", "--batch-size", "2", "--no-progress"]

    def programs(*sweep, out):
        cache.clear()  # each command starts without compiled programs
        before = compiles[0]
        assert main([*base, *sweep, "--out", str(tmp_path / out)]) == 0
        return compiles[0] - before

    programs("--P", "0.8", "--stress", "0.1", out="warm-up")  # one-off compiles of jax-md
    one = programs("--P", "0.8", "--stress", "0.1", out="one")
    sweep = programs("--P", "0.7", "--P", "0.8", "--P", "0.9", "--stress", "0.05",
                     "--stress", "0.1", "--stress", "0.2", out="sweep")
    assert one > 0  # a command without cached programs compiles each once
    assert sweep == one, (one, sweep)
    # a second command of an equal model (same sample and switches) compiles nothing
    before = compiles[0]
    assert main([*base, "--P", "0.6", "--stress", "0.3", "--out", str(tmp_path / "again")]) == 0
    assert compiles[0] == before



def test_a_batch_over_two_devices_runs_its_next_chunk_on_the_same_program():
    """On two devices (the command line's layout on a 2-core machine) a batch comes back
    laid over them from one call of ``simulate.run``, while the next call's parameters
    come fresh from the host, as every chunk of a sweep's loop (``sweep.run``) calls it:
    both are laid over the same devices, so the next chunk compiles nothing (it compiled
    the chunk program a second time when the parameters stayed on the host)."""
    import os
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import jax
        from jax import monitoring
        import nanogel_jax as ng
        from nanogel_jax import simulate
        assert jax.local_device_count() == 2
        compiles = [0]
        def count(event, duration, **kwargs):
            if event == "/jax/core/compile/backend_compile_duration":
                compiles[0] += 1
        monitoring.register_event_duration_secs_listener(count)
        model = ng.make_model(2, 3, loading="stress")
        params = ng.Params(stress=0.05)
        state = ng.stack_states([ng.init_state(model, s) for s in (0, 1)])
        state, _ = simulate.run(model, state, params, 20, record_every=20)
        assert simulate.batch_mesh(state) is not None  # laid over the two devices
        first = compiles[0]
        state, _ = simulate.run(model, state, params, 20, record_every=20)
        print("COMPILES", first, compiles[0] - first)
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    first, again = map(int, out.stdout.split("COMPILES")[-1].split())
    assert first > 0 and again == 0, (first, again)
