"""Every notebook in notebooks/ is stored without outputs and executes without error."""

import re
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import NOTEBOOK_XLA_FLAGS

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


def test_the_documentation_renders_every_notebook():
    """The docs' navigation (mkdocs.yml) lists exactly the notebooks of notebooks/, each of which exists."""
    nav = (Path(__file__).parent.parent / "mkdocs.yml").read_text()
    listed = sorted(re.findall(r"notebooks/([\w.-]+\.ipynb)", nav))
    assert listed == [p.name for p in NOTEBOOKS] and len(listed) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stripped(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: outputs not stripped"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path, monkeypatch):
    # The kernel runs with the user's XLA flags and the suite's emitter option (conftest).
    monkeypatch.setenv("XLA_FLAGS", NOTEBOOK_XLA_FLAGS)
    nb = nbformat.read(path, as_version=4)
    # kernel "python3" runs this interpreter (jupyter_client substitutes sys.executable for "python"),
    # so the kernel sees the same installed vbijax; the notebook's folder is its working directory.
    client = NotebookClient(nb, timeout=300, kernel_name="python3", allow_errors=False,
                            resources={"metadata": {"path": str(path.parent)}})
    start = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - start
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    print(f"{path.name}: {elapsed:.1f} s with {sys.executable}")
