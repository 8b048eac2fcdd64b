"""--help shows the defaults that say something: never None, never a flag's, always a choice's."""

from nanogel_jax.cli import build_parser


def _commands():
    return next(a for a in build_parser()._actions if isinstance(a.choices, dict)).choices


def test_stretch_help_shows_the_defaults_that_matter():
    text = " ".join(_commands()["stretch"].format_help().split())  # independent of wrapping
    assert "--integrator {rk4,heun,euler} integrator of the motion" in text
    assert "(nanogel_jax/integrators) (default: rk4)" in text
    assert "--reform-law {published,consistent} reform rate law" in text
    assert "(nanogel_jax/kinetics.py) (default: published)" in text
    assert "(default: None)" not in text
    assert "--no-progress no progress bar" in text
    assert "--no-progress no progress bar (default" not in text
    assert "(default: True)" not in text and "(default: False)" not in text
    assert "(repeatable; default 0.8)" in text  # --P states its own default


def test_no_command_help_shows_a_none_default():
    for name, parser in _commands().items():
        if parser.formatter_class.__module__ == "nanogel_jax.cli":
            assert "(default: None)" not in parser.format_help(), name


def test_every_command_is_listed_once_with_the_help_of_its_own_parser():
    """`nanogel --help` lists every command from the table, and each module's parser shows
    the same line (the table is its one home)."""
    from nanogel_jax.cli import COMMANDS, command_help

    full = next(a for a in build_parser()._actions if isinstance(a.choices, dict))
    assert list(full.choices) and set(full.choices) == set(COMMANDS)
    lines = {c.dest: c.help for c in full._choices_actions}
    assert all(lines[name] == command_help(name) for name in COMMANDS)


def test_help_and_argument_errors_import_no_jax(fresh_python):
    """`nanogel --help`, a mistyped command, every command's own --help and an argument
    error of each answer from the command table and the JAX-free option tables
    (parameters.py, glsm/options.py)."""
    from nanogel_jax.cli import COMMANDS

    tries = [["--help"], ["stretchh"], []] + [[c, "--help"] for c in COMMANDS] + [
        [c, "--no-such-option"] for c in COMMANDS]
    code = ("import sys\nfrom nanogel_jax.cli import main\n"
            f"for argv in {tries!r}:\n"
            "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
            "print(sorted(m for m in sys.modules if m == 'jax' or m.startswith('jax.')))")
    run = fresh_python(code)
    assert run.stdout.strip().splitlines()[-1] == "[]", run.stdout[-500:]
    assert "invalid choice: 'stretchh'" in run.stderr and "glsm-hexagon" in run.stdout


def test_the_switch_table_is_the_one_home_of_the_model_options():
    """switches.py: its named choices are the registries' own, Model and build_topology
    take its defaults, and every option it generates reaches the model it names."""
    import argparse
    import dataclasses

    from nanogel_jax import chemistry, integrators, kinetics
    from nanogel_jax.cli_core import add_model_options, model_and_params
    from nanogel_jax.lattice import build_topology
    from nanogel_jax.model import Model
    from nanogel_jax.switches import MODEL, SAMPLE

    assert set(MODEL["integrator"].choices) == set(integrators.INTEGRATORS)
    assert kinetics.SCHEMES == MODEL["scheme"].choices
    assert kinetics.REFORM_LAWS == MODEL["reform_law"].choices
    assert chemistry.CHEMISTRIES == MODEL["chemistry"].choices
    defaults = {f.name: f.default for f in dataclasses.fields(Model)}
    assert all(defaults[name] == s.default for name, s in MODEL.items())
    topo = build_topology(2, 3)
    assert all(getattr(topo, name) == s.default for name, s in SAMPLE.items()
               if name not in ("rows", "cols"))

    p = argparse.ArgumentParser()
    add_model_options(p)
    args = p.parse_args(["--rows", "2", "--cols", "3", "--row-gap", "1.1", "--valence", "6",
                         "--valence-counts-intra", "--pick-order", "random", "--integrator",
                         "heun", "--scheme", "published", "--reform-law", "consistent",
                         "--excluded-volume", "--chemistry", "any", "--no-reform",
                         "--refresh-every", "3", "--skin", "0.3"])
    model, _ = model_and_params(args)
    t = model.topology
    assert (t.rows, t.cols, t.row_gap, t.valence, t.intra_counts, t.pick_order) == (
        2, 3, 1.1, 6, True, "random")
    assert (model.integrator, model.scheme, model.reform_law, model.excluded_volume,
            model.chemistry, model.reform, model.refresh_every, model.skin) == (
        "heun", "published", "consistent", True, "any", False, 3, 0.3)
    plain, _ = model_and_params(p.parse_args(["--rows", "2", "--cols", "3"]))
    assert plain.reform and not plain.topology.intra_counts
    assert all(getattr(plain, name) == s.default for name, s in MODEL.items())
