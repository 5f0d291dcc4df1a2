"""notebooks/03_tuning.ipynb runs top to bottom (a few tuning steps, 8 Monte Carlo samples).

Its own file so that pytest-xdist runs it beside, not after, the other notebooks.
"""

from __future__ import annotations

import pytest
from test_notebooks import NOTEBOOKS, run_notebook


@pytest.mark.slow
def test_tuning_notebook_runs_top_to_bottom(tmp_path, monkeypatch):
    (path,) = [p for p in NOTEBOOKS if p.name == "03_tuning.ipynb"]
    run_notebook(path, tmp_path, monkeypatch)
