"""The scene commands: bad options fail with one line and write nothing; --resume."""

import json

import pytest

from nanogel_jax import io
from nanogel_jax.cli import main

TINY = ["--rows", "2", "--cols", "3", "--n-equilibrate", "50", "--no-progress"]
WEIBULL = ["weibull", *TINY, "--P", "1.0", "--stress", "0.004", "--stress", "0.03",
           "--seeds", "2", "--horizon", "400", "--check-every", "200"]


def _one_error_line(capsys, *words):
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], err[0]


def test_unknown_scene_fails(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-scene"])
    assert exc.value.code != 0
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["weibull", "--stress", "-0.01"], ["stress", "outside its allowed range"]),
    (["stretch", "--seeds", "0"], ["--seeds", ">= 1"]),
    (["rate-sweep", "--speed", "0"], ["--speed", "> 0"]),
])
def test_bad_options_fail_with_one_line_and_write_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "run"
    assert main([*argv, *TINY, "--out", str(out)]) == 2
    _one_error_line(capsys, *words)
    assert not out.exists()


def test_resume_folder_of_another_command_fails(tmp_path, capsys):
    out = tmp_path / "run"
    io.open_run_folder(out, "creep", {"x": 1})
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["stretch", *TINY, "--out", str(out), "--resume"]) == 2
    _one_error_line(capsys, "belongs to command 'creep'", "'stretch'")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _numbers(folder):
    r = json.loads((folder / io.RESULT).read_text())
    return {k: r[k] for k in ("per_P", "sigma", "seeds", "sigma_b_of_P")}


def test_resume_after_a_kill_gives_identical_numbers(tmp_path, monkeypatch):
    whole = tmp_path / "whole"
    assert main([*WEIBULL, "--out", str(whole)]) == 0

    cut = tmp_path / "cut"
    real = io.save_part
    calls = []

    def dies_after_first(*a, **k):
        if calls:
            raise KeyboardInterrupt  # the sweep is killed while computing its second part
        calls.append(a)
        return real(*a, **k)

    monkeypatch.setattr(io, "save_part", dies_after_first)
    assert main([*WEIBULL, "--out", str(cut)]) == 130
    assert len(list((cut / io.PARTS).iterdir())) == 1 and not (cut / io.RESULT).exists()
    monkeypatch.setattr(io, "save_part", real)
    assert main([*WEIBULL, "--out", str(cut), "--resume"]) == 0
    assert _numbers(cut) == _numbers(whole)
    assert (cut / "weibull.png").exists()
