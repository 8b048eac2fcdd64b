"""Interrupts: Ctrl-C (SIGINT) and SIGTERM stop a sweep with one line and exit status
130 / 143 at any point, the finished parts stay, and --resume completes the sweep with
the numbers of an uninterrupted run."""

import json
import signal
import subprocess
import sys
import time

import pytest

SWEEP = ["weibull", "--rows", "2", "--cols", "3", "--horizon", "40000", "--check-every",
         "1000", "--n-equilibrate", "20", "--seeds", "2", "--P", "0.8", "--stress", "0.05",
         "--stress", "0.06", "--stress", "0.07", "--batch-size", "2", "--no-progress"]


# A test run started in the background of a shell inherits SIGINT ignored (and Python then
# keeps it ignored): the sweep is started with Ctrl-C's handler, as a terminal's foreground
# job has it (set in the child itself: no preexec_fn in a process running JAX's threads).
FOREGROUND = ("import runpy, signal; signal.signal(signal.SIGINT, signal.default_int_handler);"
              " runpy.run_module('nanogel_jax', run_name='__main__', alter_sys=True)")


def _start(out):
    return subprocess.Popen([sys.executable, "-c", FOREGROUND, *SWEEP, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _numbers(out):
    result = json.loads((out / "result.json").read_text())
    return json.dumps(result["per_P"], sort_keys=True)


@pytest.mark.slow
@pytest.mark.parametrize("sig, status, word", [(signal.SIGINT, 130, "interrupted"),
                                              (signal.SIGTERM, 143, "terminated")])
def test_interrupted_sweep_exits_cleanly_and_resumes(tmp_path, sig, status, word):
    whole = tmp_path / "whole"
    assert _start(whole).wait(timeout=600) == 0
    out = tmp_path / "cut"
    proc = _start(out)
    deadline = time.time() + 600
    while not list((out / "parts").glob("*.npz")) and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err[-2000:]
    assert f"{word}; finished parts are kept" in err and "Traceback" not in err, err[-2000:]
    assert not (out / "result.json").exists()
    resumed = subprocess.run([sys.executable, "-m", "nanogel_jax", *SWEEP, "--out", str(out),
                              "--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert _numbers(out) == _numbers(whole)


@pytest.mark.slow
def test_interrupt_while_starting_up_is_one_line(tmp_path):
    proc = _start(tmp_path / "early")
    time.sleep(3)  # importing jax and jax-md, building the parser
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err, err[-2000:]


def test_an_interrupt_swallowed_by_a_gc_callback_still_stops_the_command(tmp_path, monkeypatch):
    """Python only reports an exception raised inside a garbage-collection callback (JAX
    installs one) and goes on. The signal the handler recorded is raised again before
    the next compiled chunk, so the command still stops with its one line and 130; the
    swallowed interrupt's report stays off the terminal."""
    import gc

    from nanogel_jax import interrupts
    from nanogel_jax.cli import main

    reports = []
    monkeypatch.setattr(sys, "unraisablehook", reports.append)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        interrupts.install()

        def callback(phase, info):  # a Ctrl-C landing in a gc callback
            callback.__dict__.setdefault("hit", interrupts.on_signal(signal.SIGINT, None))

        gc.callbacks.append(callback)
        try:
            gc.collect()  # the KeyboardInterrupt raised in the callback is swallowed
        finally:
            gc.callbacks.remove(callback)
        assert reports == []  # a recorded interrupt's report is dropped
        code = main(["weibull", "--rows", "2", "--cols", "3", "--n-equilibrate", "0",
                     "--seeds", "1", "--P", "0.8", "--stress", "0.05", "--horizon", "200",
                     "--check-every", "100", "--no-progress", "--out", str(tmp_path / "w")])
        assert code == 130
        interrupts.raise_pending()  # handled: nothing pending any more
    finally:
        interrupts.clear()
        for s, handler in saved.items():
            signal.signal(s, handler)
    # with no signal recorded, an unraisable interrupt is reported as before
    import types

    sys.unraisablehook(types.SimpleNamespace(exc_value=KeyboardInterrupt()))
    assert len(reports) == 1


def test_the_interrupt_line_says_how_to_continue(tmp_path, monkeypatch, capsys):
    """A command with --resume is told to rerun with it; one that resumes by itself when
    rerun (nanogel readings run) is told to rerun the same command."""
    from nanogel_jax.cli import main
    from nanogel_jax.experiments import readings
    from nanogel_jax.scenes import stress_cli

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(readings, "status_table", interrupt)
    assert main(["readings", "status", "validation", "--out", str(tmp_path)]) == 130
    assert "interrupted; finished parts are kept: rerun the same command to continue" in (
        capsys.readouterr().err)
    monkeypatch.setattr(stress_cli, "_constant_stress", interrupt)
    assert main(["weibull", "--out", str(tmp_path / "w")]) == 130
    assert "rerun with --resume to continue" in capsys.readouterr().err
