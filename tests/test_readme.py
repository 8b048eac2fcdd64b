"""The README's Python example runs as printed and prints the bond counts."""

import re
from pathlib import Path


def test_readme_python_example(capsys):
    text = (Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    exec(compile(blocks[0], "README.md", "exec"), {})
    out = capsys.readouterr().out
    counts = eval(out.strip().splitlines()[-1], {})
    assert set(counts) == {"n_total", "n_stable", "n_labile"}
    assert counts["n_total"] == counts["n_stable"] + counts["n_labile"] > 0
