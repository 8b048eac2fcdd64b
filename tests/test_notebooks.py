"""Every notebook in notebooks/ executes from top to bottom (nbclient, kernel python3).

Slow: each starts a kernel and compiles its scenes (20-90 s each on 2 cores).
"""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def test_every_capability_has_a_notebook():
    names = {p.stem for p in NOTEBOOKS}
    assert {"stretch", "fracture_weibull", "rate_sweep", "tune",
            "glsm_creep_relaxation"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path):
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
