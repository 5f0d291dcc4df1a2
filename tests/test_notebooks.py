"""Every notebook under notebooks/ runs top to bottom in a fresh kernel (DESIGN.md section 7).

Uses nbclient, nbformat and ipykernel from the `test` extra.
"""

from __future__ import annotations

import pathlib

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
# Run from their own test files, so that pytest-xdist (--dist loadfile) puts them on the
# other worker than this file's notebooks.
ELSEWHERE = {"03_tuning.ipynb": "test_notebook_tuning.py"}


def test_there_are_notebooks():
    assert NOTEBOOKS, "no notebooks under notebooks/"
    for name, test_file in ELSEWHERE.items():
        assert (pathlib.Path(__file__).parent / test_file).exists(), (name, test_file)


HERE = [p for p in NOTEBOOKS if p.name not in ELSEWHERE]


@pytest.mark.slow
@pytest.mark.parametrize("path", HERE, ids=[p.name for p in HERE])
def test_notebook_runs_top_to_bottom(path, tmp_path, monkeypatch):
    run_notebook(path, tmp_path, monkeypatch)


def run_notebook(path, tmp_path, monkeypatch):
    """Execute the notebook in a fresh kernel (small sizes); fail on the first error."""
    monkeypatch.setenv("MPLBACKEND", "Agg")  # the kernel inherits it: figures are never shown
    monkeypatch.setenv("LAUNCHJAX_MC_SAMPLES", "8")  # the Monte Carlo notebooks at a small N
    monkeypatch.setenv("LAUNCHJAX_TUNE_STEPS", "3")  # the tuning notebook: a few steps
    notebook = nbformat.read(path, as_version=4)
    nbformat.validate(notebook)
    client = nbclient.NotebookClient(
        notebook,
        timeout=600,  # per cell
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},  # files a notebook writes go here
    )
    client.execute()  # raises CellExecutionError, with the traceback, at the first failing cell
    errors = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.outputs
        if output.output_type == "error"
    ]
    assert not errors, errors
