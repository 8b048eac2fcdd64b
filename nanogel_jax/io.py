"""Run folders: ``result.json`` (parameters, versions, seeds, numbers), arrays in ``.npz``.

A run folder belongs to one command with one set of options, recorded in its manifest
``run.json``; nothing in a folder is trusted without it. Writing is atomic (write to a
temporary file, then rename), so an interrupted run never leaves a half-written result;
:func:`open_run_folder` refuses a non-empty folder without a manifest, a folder that
already holds a run (without ``resume``), and, with ``resume=True``, a folder written by
a different command or with different options.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

MANIFEST = "run.json"
# Options that earlier versions recorded in the manifest of every command, at this
# value, and that only some commands have now (the pulling speed became the stretch
# configuration's): a manifest holding one its command no longer has still resumes.
RETIRED_OPTIONS = {"speed": 0.0}
# Options added since run folders were first written, with the value every run before
# them ran with: a manifest without one resumes under a command that gives it that value.
ADDED_OPTIONS = {"prepare_with": "default"}
RESULT = "result.json"
LOG = "log.txt"  # every command run in the folder: its line, output, status, wall time

# The run folders opened while a command line runs (nanogel_jax.cli logs into them);
# None outside one (library use keeps no list).
OPENED: list[Path] | None = None


class RunFolderError(ValueError):
    """A run folder cannot be used as asked (a file, not empty without a manifest, holds a
    run, belongs to another command or options, or a manifest or part is damaged)."""


def source_commit() -> str | None:
    """Git commit of the package's source tree (``+dirty`` with local changes), if it is
    a git checkout; ``None`` otherwise (an installed wheel)."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        def git(*args):
            return subprocess.run(["git", "-C", str(here), *args], capture_output=True,
                                  text=True, timeout=10, check=True).stdout.strip()

        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", str(here))
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def versions() -> dict[str, str]:
    """Versions of Python, the numerical packages and the source commit, recorded in every
    result (so that a result can be regenerated from the code that produced it)."""
    import jax
    import jaxlib

    from . import __version__

    out = {
        "nanogel_jax": __version__,
        "source_commit": source_commit(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "backend": jax.default_backend(),
        "devices": jax.device_count(),  # a batch is sharded over them
    }
    return out


def to_jsonable(obj: Any) -> Any:
    """Convert numpy/jax scalars and arrays (nested in dicts/lists) to plain JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        return to_jsonable(np.asarray(obj).tolist())
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; results are for everyone to read
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str | Path, obj: Any) -> Path:
    """Atomically write ``obj`` (made JSON-safe) to ``path``."""
    path = Path(path)
    text = json.dumps(to_jsonable(obj), indent=2, sort_keys=False) + "\n"
    _atomic_write_bytes(path, text.encode())
    return path


def read_json(path: str | Path) -> Any:
    with open(path) as f:
        return json.load(f)


def write_npz(path: str | Path, **arrays: Any) -> Path:
    """Atomically write arrays to a compressed ``.npz`` file."""
    import io as _io

    path = Path(path)
    buf = _io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    _atomic_write_bytes(path, buf.getvalue())
    return path


# What a run writes into its folder: with --overwrite only such a folder is cleared.
RUN_FOLDER_SUFFIXES = (".json", ".npz", ".png", ".txt", ".md")


def _clear_run_folder(path: Path) -> None:
    """Delete ``path`` if it holds only what runs write (``RunFolderError`` naming the
    first other entry: --overwrite never deletes a user's files)."""
    import shutil

    for entry in sorted(path.rglob("*")):
        if entry.is_dir() and entry.relative_to(path).parts[0] in (PARTS, "figures"):
            continue
        if entry.is_dir() or entry.suffix not in RUN_FOLDER_SUFFIXES:
            raise RunFolderError(
                f"--overwrite: {entry} is not a file a run writes, so {path} is not cleared; "
                "choose another --out or empty that folder yourself")
    shutil.rmtree(path)


def current_options(recorded: dict[str, Any], known) -> dict[str, Any]:
    """``recorded`` (a manifest's options) without the :data:`RETIRED_OPTIONS` at their
    value that are not among ``known`` (the options the command has now)."""
    return {k: v for k, v in recorded.items()
            if not (k in RETIRED_OPTIONS and k not in known and v == RETIRED_OPTIONS[k])}


def open_run_folder(
    path: str | Path, command: str, options: dict[str, Any], resume: bool = False,
    overwrite: bool = False,
) -> Path:
    """Create (or, with ``resume``, reopen) the run folder of ``command`` with ``options``;
    with ``overwrite``, first clear a folder that holds only files runs write
    (:data:`RUN_FOLDER_SUFFIXES`, ``parts/``, ``figures/``).

    Raises :class:`RunFolderError` (one line naming the folder and what to do) if
    ``path`` is a file or cannot be created or written; if it is a non-empty folder
    without a run manifest (its contents belong to no known run, so nothing in it is
    used); if it already holds a run and ``resume`` is false (nothing is overwritten);
    if ``resume`` is true and the folder was written by another command or with other
    options; or if its manifest cannot be read.
    """
    path = Path(path)
    manifest = path / MANIFEST
    record = {"command": command, "options": to_jsonable(options)}
    if path.exists() and not path.is_dir():
        raise RunFolderError(f"--out {path} is a file, not a run folder; choose another --out")
    if overwrite and resume:
        raise RunFolderError("--overwrite and --resume exclude each other: --resume "
                             "continues the run in --out, --overwrite starts it again")
    if overwrite and path.exists():
        _clear_run_folder(path)
    if manifest.exists():
        if not resume:
            raise RunFolderError(
                f"run folder {path} already holds a run; pass --resume to continue it "
                "or choose another --out"
            )
        old = read_manifest(path)
        old["options"] = current_options(old.get("options", {}), record["options"])
        for k, v in ADDED_OPTIONS.items():
            if k not in old["options"] and record["options"].get(k) == v:
                old["options"][k] = v
        if old.get("command") != command:
            raise RunFolderError(
                f"run folder {path} belongs to command {old.get('command')!r}, not {command!r}"
            )
        if old.get("options") != record["options"]:
            diff = sorted(
                k
                for k in set(old.get("options", {})) | set(record["options"])
                if old.get("options", {}).get(k) != record["options"].get(k)
            )
            raise RunFolderError(
                f"run folder {path} was written with different options ({', '.join(diff)})"
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise RunFolderError(f"run folder {path} is not writable; cannot continue it")
        if OPENED is not None:
            OPENED.append(path)
        return path
    try:
        non_empty = path.exists() and any(path.iterdir())
    except OSError as exc:
        raise RunFolderError(f"cannot read --out {path}: {exc.strerror or exc}") from None
    if non_empty:
        what = "--resume given but" if resume else "--out"
        raise RunFolderError(
            f"{what} {path} is not empty and holds no run manifest ({MANIFEST}), so it is "
            "no run folder and nothing in it is used; choose another --out, or empty or "
            "delete that folder"
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
        write_json(manifest, {**record, "versions": versions()})
    except OSError as exc:
        raise RunFolderError(
            f"cannot create run folder {path}: {exc.strerror or exc}; choose another --out"
        ) from None
    if OPENED is not None:
        OPENED.append(path)
    return path


def append_log(folder: str | Path, text: str) -> None:
    """Append ``text`` to the run folder's :data:`LOG` (never fails a finished command:
    an unwritable log is reported on stderr)."""
    try:
        with open(Path(folder) / LOG, "a", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        import sys

        print(f"cannot write {Path(folder) / LOG}: {exc.strerror or exc}", file=sys.stderr)


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The manifest (``run.json``) of a run folder; :class:`RunFolderError` naming the file
    if it cannot be read or is not a manifest."""
    manifest = Path(folder) / MANIFEST
    try:
        old = read_json(manifest)
    except (OSError, ValueError) as exc:  # json.JSONDecodeError and UnicodeDecodeError
        raise RunFolderError(f"run manifest {manifest} cannot be read ({exc}); delete the "
                             "folder to start again or choose another --out") from None
    if not isinstance(old, dict) or not isinstance(old.get("options", {}), dict):
        raise RunFolderError(f"run manifest {manifest} is not a run manifest (no command and "
                             "options); delete the folder to start again or choose another "
                             "--out")
    return old


# --- sweeps: one file per finished part, so that --resume loses nothing --------------

PARTS = "parts"


def part_path(folder: str | Path, name: str) -> Path:
    """Where the finished part ``name`` of a sweep (e.g. ``P0.8``) is kept."""
    return Path(folder) / PARTS / f"{name}.npz"


def save_part(folder: str | Path, name: str, arrays: dict[str, Any]) -> Path:
    """Atomically write one finished part (a batch of realisations) of a sweep."""
    return write_npz(part_path(folder, name), **arrays)


def load_part(folder: str | Path, name: str) -> dict[str, np.ndarray] | None:
    """The arrays of part ``name`` if it was finished before (``--resume``), else None.

    A part that cannot be read (truncated, empty, not an ``.npz``) raises
    :class:`RunFolderError` naming the file.
    """
    path = part_path(folder, name)
    if not path.exists():
        return None
    try:
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, zlib.error) as exc:
        raise RunFolderError(
            f"finished part {path} is damaged ({type(exc).__name__}: {exc}); delete that "
            "file and rerun with --resume to recompute it"
        ) from None


def sweep_part(folder: str | Path, name: str, compute) -> tuple[dict[str, np.ndarray], bool]:
    """Load part ``name`` or compute it with ``compute() -> dict`` and save it at once.

    Returns ``(arrays, resumed)``. The computed arrays go through the same ``.npz``
    round trip as resumed ones, so an interrupted-and-resumed sweep and an
    uninterrupted one produce bit-identical numbers.
    """
    arrays = load_part(folder, name)
    if arrays is not None:
        return arrays, True
    save_part(folder, name, compute())
    return load_part(folder, name), False
