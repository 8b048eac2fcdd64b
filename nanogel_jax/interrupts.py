"""Ctrl-C and SIGTERM as a clean stop that cannot be lost.

The console script (``cli.entry``) handles both signals with :func:`on_signal`, which
records the signal and raises :class:`KeyboardInterrupt` (:class:`Terminated` for
SIGTERM) where the program is. Python swallows an exception raised inside a
garbage-collection callback (JAX installs one): it reports it through
``sys.unraisablehook`` and goes on. The recorded signal is therefore raised again by
:func:`raise_pending`, which the chunk loop of ``simulate.run`` calls between compiled
calls and ``cli.main`` when the command returns, so the command still stops with its one
line and exit status; :func:`install` keeps the swallowed interrupt's report (a
traceback) off the terminal.
"""

from __future__ import annotations

import signal
import sys

_pending: int | None = None


class Terminated(KeyboardInterrupt):
    """SIGTERM, turned into the same clean stop as Ctrl-C (exit status 143)."""


def _exception(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def on_signal(signum, frame):
    """Record ``signum`` and raise its interrupt here."""
    global _pending
    _pending = signum
    raise _exception(signum)


def install() -> None:
    """Handle SIGTERM, and SIGINT unless it is ignored (a background job's), with
    :func:`on_signal`; report an unraisable exception as before unless it is the
    interrupt of a recorded signal."""
    signal.signal(signal.SIGTERM, on_signal)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, on_signal)
    report = sys.unraisablehook

    def unraisable(info):
        if not (_pending is not None and isinstance(info.exc_value, KeyboardInterrupt)):
            report(info)

    sys.unraisablehook = unraisable


def clear() -> None:
    """Forget a recorded signal (its interrupt has been handled)."""
    global _pending
    _pending = None


def raise_pending() -> None:
    """Raise the interrupt of a recorded signal that has not been handled yet."""
    if _pending is not None:
        raise _exception(_pending)
