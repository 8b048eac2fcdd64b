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
    assert {"tour", "stretch", "fracture_weibull", "rate_sweep", "tune",
            "glsm_creep_relaxation"} <= names


FIGURE_CALLS = ("_figure(", "plt.subplots(", "draw_sample(")


def test_the_tour_is_committed_with_its_outputs():
    """The front door reads without running: every code cell of notebooks/tour.ipynb
    was executed in order and every cell that draws holds its image."""
    nb = nbformat.read(Path(__file__).parents[1] / "notebooks" / "tour.ipynb", as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    for c in code:
        assert not any(o.get("output_type") == "error" for o in c.outputs), c.source[:80]
        if any(call in c.source for call in FIGURE_CALLS):
            assert any("image/png" in o.get("data", {}) for o in c.outputs), c.source[:80]


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path):
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    for c in nb.cells:  # every cell that draws shows its figure
        if c.cell_type == "code" and any(call in c.source for call in FIGURE_CALLS):
            assert any("image/png" in o.get("data", {}) for o in c.outputs), c.source[:80]
