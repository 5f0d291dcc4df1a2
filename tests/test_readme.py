"""The README's worked example runs as written."""

import pathlib
import re


def test_readme_example_runs(tmp_path, monkeypatch):
    text = (pathlib.Path(__file__).parents[1] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:  # in order, in one namespace, as a reader would run them
        exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["traj"].status_name() == "ok"
    assert (tmp_path / "drop.csv").exists() and (tmp_path / "drop.nc").exists()
    assert namespace["batch"].ys.r_i.shape == (64, 301, 3)
    assert float(namespace["dh_dcd"]) > 0  # more drag: the sphere falls less far
    result = namespace["result"]
    assert len(result.table) == 64 and result.status_counts() == {"ok": 64}
    assert (tmp_path / "mc_drop" / "manifest.json").exists()
    assert namespace["ellipse"].semi_axes[0] > 0
    tuned = namespace["tuned"]
    assert tuned["loss"] < 1e-3 * tuned["initial_loss"]
