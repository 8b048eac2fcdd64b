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
import signal
import sys
import time
from pathlib import Path

from .errors import CapacityError

COMMAND_MODULES = (
    "nanogel_jax.cli_core",
    "nanogel_jax.glsm.cli",
    "nanogel_jax.scenes.cli",
    "nanogel_jax.gradients.cli",
    "nanogel_jax.reproduce",
    "nanogel_jax.experiments.readings",
)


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nanogel",
        description="Differentiable simulation of self-healing nanogel networks "
        "(nanogel_jax). Run `nanogel <command> --help` for each command's options.",
        formatter_class=Formatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for command in sub.choices.values():  # read before parsing (nanogel_jax/config.py)
        command.add_argument("--config", metavar="FILE",
                             help="options from a TOML or JSON file whose keys are the "
                             "options (or a run folder's run.json: repeat that run); "
                             "options on the command line win")
    return parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next(a.choices for a in parser._actions
                if isinstance(a, argparse._SubParsersAction))


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into the same clean stop as Ctrl-C (exit status 143)."""


def _on_sigterm(signum, frame):
    raise Terminated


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
    command = "nanogel"
    outer, io.OPENED = io.OPENED, []  # the folders this command opens (a nested one: its own)
    tee, returned = _Tee(sys.stdout), False
    try:
        with contextlib.redirect_stdout(tee):
            parser = build_parser()
            words = list(sys.argv[1:] if argv is None else argv)
            if any(w == "--config" or w.startswith("--config=") for w in words):
                from .config import expand

                words = expand(words, _subcommands(parser))
            args = parser.parse_args(words)
            command = f"nanogel {args.command}"
            code = int(args.func(args) or 0)
        returned, status = True, f"exit {code}"
    except (ValueError, TypeError, FileExistsError, FloatingPointError, CapacityError) as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        code, status = 2, f"exit 2 ({exc})"
    except KeyboardInterrupt as exc:
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"{command}: {what}; finished parts are kept: rerun with --resume to continue",
              file=sys.stderr)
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


def entry() -> None:
    """The console script: :func:`main` with SIGTERM handled like Ctrl-C. An interrupted
    command leaves at once after flushing its output (``os._exit``), without the
    interpreter's teardown, during which the XLA runtime can crash on work it was
    interrupted in."""
    signal.signal(signal.SIGTERM, _on_sigterm)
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
