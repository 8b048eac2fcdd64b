"""Command options from a file: ``nanogel <command> --config FILE``.

``FILE`` is TOML (``run.toml``) or JSON whose keys are exactly the command's options
without the leading dashes (``max-strain`` or ``max_strain``; a switch takes ``true`` /
``false``; a repeatable option a list), or a run folder's ``run.json``, whose command
must be the one given (or is taken when none is). The file's options come first and the
command line's after them, so an option given on the command line wins. Options a
manifest leaves out at their implicit values (``cli_core.IMPLICIT_OPTIONS``) take those
values from a ``run.json``, so it repeats that run.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path


def split_config(argv: list[str]) -> tuple[str | None, list[str]]:
    """``(FILE or None, argv without --config FILE)``."""
    rest, path, i = [], None, 0
    while i < len(argv):
        a = argv[i]
        if a == "--config":
            if i + 1 >= len(argv):
                raise ValueError("--config needs a file (TOML or JSON, or a run.json)")
            path, i = argv[i + 1], i + 2
            continue
        if a.startswith("--config="):
            path = a.split("=", 1)[1]
        else:
            rest.append(a)
        i += 1
    return path, rest


def _read(path: str) -> dict:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text) if p.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"--config {path}: not valid {'TOML' if p.suffix == '.toml' else 'JSON'}"
                         f" ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"--config {path}: expected a table of options, got "
                         f"{type(data).__name__}")
    return data


def _tokens(path: str, command: str, options: dict, parser: argparse.ArgumentParser):
    """The command-line tokens of ``options`` for the subcommand ``parser``."""
    by_dest = {a.dest: a for a in parser._actions if a.option_strings}
    by_name = {o.lstrip("-").replace("-", "_"): a for a in parser._actions
               for o in a.option_strings}
    tokens = []
    for key, value in options.items():
        name = key.replace("-", "_")
        action = by_name.get(name) or by_dest.get(name)
        if action is None or name in ("help", "config", "h"):
            raise ValueError(f"--config {path}: nanogel {command} has no option {key!r}")
        flag = action.option_strings[-1]
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            # by its name (``no-progress = true``) a switch is given when true; by its
            # destination (a run.json's ``"progress": false``) when it differs from the
            # default
            given = _switch(path, key, value) if name in by_name else \
                _switch(path, key, value) != action.default
            tokens += [flag] if given else []
        elif value is None:
            continue
        elif isinstance(value, list):
            if not isinstance(action, argparse._AppendAction):
                raise ValueError(f"--config {path}: option {key!r} takes one value, got "
                                 f"{value}")
            for v in value:
                tokens += [flag, _text(v)]
        else:
            tokens += [flag, _text(value)]
    return tokens


def _switch(path, key, value) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"--config {path}: switch {key!r} takes true or false, got {value!r}")
    return value


def _text(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def expand(argv: list[str], subparsers: dict[str, argparse.ArgumentParser]) -> list[str]:
    """``argv`` with ``--config FILE`` replaced by the file's options (see the module
    docstring); ``ValueError`` naming the file for what cannot be an option."""
    from .cli_core import IMPLICIT_OPTIONS, PRESET_SWITCHES
    from .io import current_options
    from .presets import PRESETS

    path, rest = split_config(argv)
    if path is None:
        return argv
    data = _read(path)
    command = rest[0] if rest and not rest[0].startswith("-") else None
    if "options" in data and "command" in data:  # a run folder's run.json
        if command is not None and command != data["command"]:
            raise ValueError(f"--config {path} is a run of nanogel {data['command']}, not "
                             f"of nanogel {command}")
        command = data["command"]
        if command not in subparsers:
            raise ValueError(f"--config {path}: unknown command {command!r}")
        dests = {a.dest for a in subparsers[command]._actions}
        options = {k: v for k, v in IMPLICIT_OPTIONS.items() if k in dests}
        options.update(current_options(data["options"], dests))
        preset = options.get("preset", "default")
        for name in ("dt", *PRESET_SWITCHES):
            if preset != "default" and options.get(name) == PRESETS[preset][name]:
                del options[name]  # the preset's own value, not an explicit option
        rest = rest[1:] if rest and rest[0] == command else rest
    else:
        if command is None:
            raise ValueError(f"--config {path}: name the command (nanogel <command> "
                             "--config FILE)")
        if command not in subparsers:
            raise ValueError(f"--config {path}: unknown command {command!r}")
        options, rest = data, rest[1:]
    return [command, *_tokens(path, command, options, subparsers[command]), *rest]
