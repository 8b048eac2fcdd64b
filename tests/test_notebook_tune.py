"""The tuning notebook executes from top to bottom and recovers the parameters."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).parents[1] / "notebooks" / "tune.ipynb"


@pytest.mark.slow  # ~1-2 min on 2 shared cores: kernel start, import, two compilations
def test_tune_notebook_executes():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    text = "".join(o.get("text", "") for o in nb.cells[3].get("outputs", []))
    assert "fitted 0.16666" in text and ("fitted 0.99999" in text or "fitted 1.00000" in text)
