"""--help shows the defaults that say something: never None, never a flag's, always a choice's."""

from nanogel_jax.cli import build_parser


def _commands():
    return next(a for a in build_parser()._actions if isinstance(a.choices, dict)).choices


def test_stretch_help_shows_the_defaults_that_matter():
    text = " ".join(_commands()["stretch"].format_help().split())  # independent of wrapping
    assert "--integrator {rk4,heun,euler} (default: rk4)" in text
    assert "--reform-law {published,consistent} (default: published)" in text
    assert "(default: None)" not in text
    assert "--no-progress no progress bar" in text
    assert "--no-progress no progress bar (default" not in text
    assert "(default: True)" not in text and "(default: False)" not in text
    assert "(repeatable; default 0.8)" in text  # --P states its own default


def test_no_command_help_shows_a_none_default():
    for name, parser in _commands().items():
        if parser.formatter_class.__module__ == "nanogel_jax.cli":
            assert "(default: None)" not in parser.format_help(), name
