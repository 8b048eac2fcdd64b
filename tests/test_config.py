"""--config FILE: options from TOML or JSON, or a run folder's run.json (repeat a run)."""

import json

from helpers import one_error_line

from nanogel_jax import io
from nanogel_jax.cli import main

PREP = ["--rows", "2", "--cols", "3", "--n-equilibrate", "0", "--no-progress"]



def _options(folder):
    return json.loads((folder / io.MANIFEST).read_text())["options"]


def test_a_toml_file_gives_the_options_and_the_command_line_wins(tmp_path):
    toml = tmp_path / "run.toml"
    toml.write_text('rows = 2\ncols = 3\nn-equilibrate = 0\nno-progress = true\n'
                    'seeds = 2\nP = [0.8, 1.0]\nkT = 3.0e-4\nvalence-counts-intra = false\n')
    by_file, by_hand = tmp_path / "file", tmp_path / "hand"
    assert main(["preparation", "--config", str(toml), "--seeds", "1",
                 "--out", str(by_file)]) == 0
    assert main(["preparation", *PREP, "--seeds", "1", "--P", "0.8", "--P", "1.0",
                 "--kT", "3e-4", "--out", str(by_hand)]) == 0
    assert _options(by_file) == _options(by_hand)
    assert _options(by_file)["seeds"] == 1 and _options(by_file)["P"] == [0.8, 1.0]
    assert (json.loads((by_file / io.RESULT).read_text())["per_P"]
            == json.loads((by_hand / io.RESULT).read_text())["per_P"])


def test_a_run_json_repeats_its_run(tmp_path):
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["preparation", *PREP, "--seeds", "1", "--chemistry", "any", "--P", "0.7",
                 "--out", str(first)]) == 0
    assert main(["preparation", "--config", str(first / io.MANIFEST), "--out",
                 str(again)]) == 0
    assert _options(again) == _options(first)  # chemistry "any" restored, not the default
    assert (json.loads((again / io.RESULT).read_text())["per_P"]
            == json.loads((first / io.RESULT).read_text())["per_P"])


def test_bad_config_files_are_refused_by_name(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("speeed = 1e-3\n")
    assert main(["stretch", "--config", str(bad)]) == 2
    one_error_line(capsys, str(bad), "no option 'speeed'")
    bad.write_text("rows = [\n")
    assert main(["stretch", "--config", str(bad)]) == 2
    one_error_line(capsys, str(bad), "not valid TOML")
    bad.write_text("paired = 1\n")
    assert main(["stretch", "--config", str(bad)]) == 2
    one_error_line(capsys, "switch 'paired' takes true or false")
    run = tmp_path / "run.json"
    run.write_text(json.dumps({"command": "weibull", "options": {}}))
    assert main(["stretch", "--config", str(run)]) == 2
    one_error_line(capsys, "is a run of nanogel weibull, not of nanogel stretch")
    assert main(["stretch", "--config", str(tmp_path / "missing.toml")]) == 2
    one_error_line(capsys, "missing.toml", "cannot read it")
