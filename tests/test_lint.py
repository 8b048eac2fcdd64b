"""The code, tests, benchmarks and notebooks pass the project's own lint rules
(``[tool.ruff]`` in pyproject.toml: pycodestyle, pyflakes, import order, bugbear,
pyupgrade), so a rule the configuration names is one the code keeps."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def test_ruff_finds_nothing():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache",
                          "--output-format", "concise", str(ROOT)],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
