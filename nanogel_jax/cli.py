"""The ``nanogel`` command line (``python -m nanogel_jax`` is the same).

Every subcommand lives with the code it runs and adds itself through a
``register(subparsers)`` function listed in :data:`COMMAND_MODULES`; this module only
assembles the parser and turns expected errors into one clear line and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import datetime
import importlib
import io as io_text
import os
import sys
import time
from pathlib import Path

from . import cores, interrupts
from .errors import CapacityError
from .interrupts import Terminated

# Every subcommand: the module that adds its options, and its line in `nanogel --help`
# (the module's own parser takes that line from here). `nanogel --help` and a mistyped
# command read this table only, without importing the modules (and JAX).
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("nanogel_jax.cli_core",
             "build, prepare and step a sample; print bond counts; draw it"),
    "draw": ("nanogel_jax.cli_core", "draw a prepared sample to PNG"),
    "prepare": ("nanogel_jax.scenes.samples",
                "prepare realisations once into a state file the scenes start from (--from)"),
    "stretch": ("nanogel_jax.scenes.cli",
                "constant-velocity stretch: stress-strain, fracture strain, P(eps), s(eps)"),
    "creep": ("nanogel_jax.scenes.cli",
              "constant stress over a horizon: p_b(sigma) and fracture times"),
    "weibull": ("nanogel_jax.scenes.cli",
                "constant stress over a horizon: p_b(sigma), Weibull fits, sigma_b(P)"),
    "rate-sweep": ("nanogel_jax.scenes.cli",
                   "fracture strain versus pulling speed for several P"),
    "preparation": ("nanogel_jax.scenes.preparation",
                    "preparation statistics: bonds surviving equilibration, P, s"),
    "tune": ("nanogel_jax.gradients.cli",
             "fit spring parameters to a stress-strain curve (optax)"),
    "reproduce": ("nanogel_jax.reproduce",
                  "the publication's experiments with the defaults, one run folder each, and "
                  "a report"),
    "readings": ("nanogel_jax.experiments.readings",
                 "the open readings put to the publication's experiments (paired pulls, "
                 "resumable)"),
    "glsm-creep": ("nanogel_jax.glsm.cli",
                   "creep of one gLSM element under constant nodal forces"),
    "glsm-relax": ("nanogel_jax.glsm.cli",
                   "stress relaxation of one element after a held strain"),
    "glsm-hexagon": ("nanogel_jax.glsm.cli", "creep of the hexagonal particle (six elements)"),
}


def command_help(name: str) -> str:
    """The line of ``name`` in ``nanogel --help``."""
    return COMMANDS[name][1]


class Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows the defaults in --help and keeps description line breaks.

    Never "(default: None)" (such an option's help says what happens without it), nothing
    for flags taking no value (a flag is off unless given), and the default of an option
    with choices even where it has no help text.
    """

    def _get_help_string(self, action):
        if action.default is None or action.nargs == 0:
            return action.help
        return super()._get_help_string(action)

    def _format_action(self, action):
        if (not action.help and action.choices is not None and action.option_strings
                and action.default not in (None, argparse.SUPPRESS)):
            action = copy.copy(action)
            action.help = "(default: %(default)s)"
        return super()._format_action(action)


def build_parser(command: str | None = "all") -> argparse.ArgumentParser:
    """The ``nanogel`` parser. ``command="all"``: every subcommand with its options;
    a command's name: that command's module adds its options (and those of the commands
    it registers with it), the others are listed by name and help only; ``None``: only
    the list (``nanogel --help``, a mistyped command), importing no module."""
    parser = argparse.ArgumentParser(
        prog="nanogel",
        description="Differentiable simulation of self-healing nanogel networks "
        "(nanogel_jax). Run `nanogel <command> --help` for each command's options.",
        epilog="environment:\n"
        "  NANOGEL_COMPILATION_CACHE=off  compile every program again (default: keep them\n"
        f"                                 in {COMPILATION_CACHE})\n"
        "  NANOGEL_CPU_DEVICES=off|N      JAX's CPU layout, or N devices (default: one "
        "device per core,\n"
        "                                 each batch laid over them; docs/performance.md)",
        formatter_class=Formatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="command", required=True)
    wanted = (dict.fromkeys(m for m, _ in COMMANDS.values()) if command == "all" else
              [COMMANDS[command][0]] if command in COMMANDS else [])
    for name in wanted:
        importlib.import_module(name).register(sub)
    for name, (_, text) in COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=text)
    for parser_of_command in sub.choices.values():  # read before parsing (config.py)
        parser_of_command.add_argument(
            "--config", metavar="FILE", help="options from a TOML or JSON file whose keys "
            "are the options (or a run folder's run.json: repeat that run); options on the "
            "command line win")
    return parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next(a.choices for a in parser._actions
                if isinstance(a, argparse._SubParsersAction))


class _Tee(io_text.TextIOBase):
    """Writes to the stream it wraps and keeps a copy (the run log)."""

    def __init__(self, stream):
        self.stream, self.copy = stream, io_text.StringIO()

    def write(self, text):
        self.copy.write(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


def main(argv: list[str] | None = None) -> int:
    """Run one ``nanogel`` command; expected errors give one line and exit status 2, an
    interrupt (Ctrl-C, or SIGTERM under :func:`entry`) at any point one line and 130
    (143): every finished part of a sweep is already on disk for ``--resume``.

    Every run folder the command opened gets an entry in its ``log.txt``: the date, the
    command line, what it printed, its exit status and wall time."""
    from . import io

    t0 = time.perf_counter()
    started = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    command, again = "nanogel", "rerun with --resume to continue"
    outer, io.OPENED = io.OPENED, []  # the folders this command opens (a nested one: its own)
    tee, returned = _Tee(sys.stdout), False
    try:
        with contextlib.redirect_stdout(tee):
            words = list(sys.argv[1:] if argv is None else argv)
            parser = build_parser(words[0] if words and not words[0].startswith("-") else None)
            if any(w == "--config" or w.startswith("--config=") for w in words):
                from .config import expand

                words = expand(words, _subcommands(parser))
            args = parser.parse_args(words)
            command = f"nanogel {args.command}"
            if not hasattr(args, "resume"):  # resumes when rerun (nanogel readings run)
                again = "rerun the same command to continue"
            code = int(args.func(args) or 0)
            interrupts.raise_pending()  # an interrupt Python swallowed on the way
        returned, status = True, f"exit {code}"
    except (ValueError, TypeError, FileExistsError, FloatingPointError, CapacityError) as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        code, status = 2, f"exit 2 ({exc})"
    except KeyboardInterrupt as exc:
        interrupts.clear()
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"{command}: {what}; finished parts are kept: {again}", file=sys.stderr)
        code = 143 if isinstance(exc, Terminated) else 130
        status = f"exit {code} ({what})"
    finally:
        opened, io.OPENED = io.OPENED, outer
    wall = time.perf_counter() - t0
    line = " ".join(sys.argv[1:] if argv is None else argv)
    for folder in dict.fromkeys(opened):
        io.append_log(folder, f"## {started} nanogel {line}\n{tee.copy.getvalue()}"
                              f"{status}, wall time {wall:.1f} s\n\n")
    if returned and getattr(args, "verbose_time", True):
        print(f"[{args.command}] wall time {wall:.1f} s", file=sys.stderr)
    return code


# The console script keeps the programs it compiles here (JAX's persistent compilation
# cache, every program however quick its compilation: about 2 MiB for a scene), so that
# the next command of the same scene and sample reads them back instead of compiling
# them again (benchmarks/compile_cache.py); NANOGEL_COMPILATION_CACHE=off, or JAX's own
# JAX_COMPILATION_CACHE_DIR and JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS, override it.
COMPILATION_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) \
    / "nanogel_jax" / "xla"


def use_compilation_cache(environ=os.environ) -> str | None:
    """Point JAX's persistent compilation cache at :data:`COMPILATION_CACHE` (through
    the environment, before JAX is imported), unless the user chose otherwise; returns
    the directory in use."""
    if environ.get("NANOGEL_COMPILATION_CACHE", "").lower() in ("off", "0", "no"):
        return None
    environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(COMPILATION_CACHE))
    environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    return environ["JAX_COMPILATION_CACHE_DIR"]


def entry() -> None:
    """The console script: :func:`main` with SIGTERM handled like Ctrl-C and neither
    lost (:mod:`nanogel_jax.interrupts`), the
    persistent compilation cache (:func:`use_compilation_cache`) and one device per CPU
    core (:func:`nanogel_jax.cores.use_cpu_cores`), both set before JAX starts. An
    interrupted command leaves at once after flushing its output (``os._exit``), without
    the interpreter's teardown, during which the XLA runtime can crash on work it was
    interrupted in."""
    use_compilation_cache()
    cores.use_cpu_cores()
    interrupts.install()
    code = main()
    if code in (130, 143):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def out_dir(path: str | None, default: str) -> Path:
    """The run folder: ``--out`` or ``runs/<default>``."""
    return Path(path) if path else Path("runs") / default


if __name__ == "__main__":
    entry()
