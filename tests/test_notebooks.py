"""Every notebook in ``notebooks/`` runs top to bottom (at its reduced ``QUICK`` size);
three of them in the slow suite only (``SLOW_NOTEBOOKS``).

Each notebook reads ``STICKSLIP_NOTEBOOK_QUICK=1`` from the environment, which the kernel
inherits from this process, and then runs a coarse grid. A cell that raises fails the test
with the cell's traceback. New notebooks are picked up by the glob.

The kernels use the package's persistent compilation cache as a user's notebook does
(``STICKSLIP_JAX_COMPILATION_CACHE``, default ``~/.cache/stickslip_jax/jax``), shared
with the other tests and their subprocesses: a notebook does not recompile what the one
before it, or another test, compiled (the same system, indicators and chunk shape), and
a rerun compiles little.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 600
#: Notebooks are committed without outputs (or with small ones only).
MAX_NOTEBOOK_BYTES = 100_000

# The kernel must be this interpreter (the venv with the package installed): jupyter_client
# replaces the native kernelspec's ``python`` by ``sys.executable``; the first cell checks it.
_CHECK_KERNEL = f"""\
import sys
assert sys.prefix == {sys.prefix!r}, f"kernel runs {{sys.executable}}, not {sys.executable!r}"
import os
assert os.environ.get("STICKSLIP_NOTEBOOK_QUICK") == "1"
"""


def test_notebooks_found():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOK_DIR}"


#: Notebooks run by the slow suite only (``-m slow``): about 30-45 s each with an empty
#: compilation cache, nearly all of it compiling; what they call is tested on its own
#: (the sections: ``test_baseline.py``; gradients: ``test_gradients.py``; the maxima and
#: orbit diagrams: ``test_maxima.py``, ``test_plotting_orbit.py``). The quick start and
#: a user's own system run in the default suite.
SLOW_NOTEBOOKS = {"02_paper_reproduction.ipynb", "03_gradients.ipynb", "05_orbit_diagrams.ipynb"}


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW_NOTEBOOKS else p for p in NOTEBOOKS],
    ids=[p.name for p in NOTEBOOKS],
)
def test_notebook_runs(path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("STICKSLIP_NOTEBOOK_QUICK", "1")
    size = path.stat().st_size
    assert size < MAX_NOTEBOOK_BYTES, f"{path.name} is {size} bytes: clear its outputs"
    nb = nbformat.read(path, as_version=4)
    nb.cells.insert(0, nbformat.v4.new_code_cell(_CHECK_KERNEL))
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    client.execute()  # raises CellExecutionError (with the traceback) on any cell error
