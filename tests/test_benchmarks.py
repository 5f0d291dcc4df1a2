"""The benchmark scripts run and print valid JSON lines; the report is built from them.

Every script `benchmarks/NAME.py` (not `_common`, `__main__`, `report`) runs once with
`--smoke`, through the suite runner (`python -m benchmarks --smoke --only ...`, two scripts at
a time), so a new script is picked up without a change here. Smoke sizes only (the cheapest
workloads: NESC 06, one chunk of 4, one parameter); timings are never asserted. Then
`benchmarks.report` turns the smoke results into the markdown, the plot and the README table
(into tmp_path, with a copy of the README).
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

from benchmarks import __main__ as suite
from benchmarks import report

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPTS = suite.discover()
ORDER = ["montecarlo_throughput", "scipy_compare", "work_precision", "single_flight"]
ORDER += ["gradient_cost", "rocketpy_compare", "scaling"]
"""Longest first, two at a time; scaling after montecarlo_throughput, whose chunk of 4 of the
NESC 06 campaign it then loads from the shared cache."""

REQUIRED = {
    # script: (what of the records checked, fields each of them must have)
    "single_flight": (
        "single_flight",
        {"scenario", "compile_s", "median_s", "solver_steps", "warm_cache_compile_s"},
    ),
    "gradient_cost": (
        "gradient_cost",
        {"n", "config", "loss_compile_s", "loss_median_s", "peak_rss_mib"},
    ),
    "montecarlo_throughput": (
        "montecarlo_chunk",
        {"chunk", "compile_s", "trajectories_per_s", "peak_rss_mib"},
    ),
    "scaling": ("scaling_batch", {"batch", "trajectories_per_s", "peak_rss_mib", "scenario"}),
    "campaign_costs": ("campaign_cost", {"variant", "compile_s", "ratio_median", "chunk"}),
}
"""Fields the report reads, per script (other scripts: `what` and `machine` only)."""


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """Run every script's smoke size through the suite runner; (results file, its run).

    The scripts share one persistent compilation cache (JAX_COMPILATION_CACHE_DIR), so that a
    program two of them build (the NESC 06 campaign's chunk of 4, the small eager helpers) is
    compiled once; single_flight's processes use their own, empty one."""
    out = tmp_path_factory.mktemp("bench") / "smoke.jsonl"
    cache = tmp_path_factory.mktemp("jax-cache")
    cmd = [sys.executable, "-m", "benchmarks", "--smoke", "--no-report", "--out", str(out)]
    order = [n for n in ORDER if n in SCRIPTS] + [n for n in SCRIPTS if n not in ORDER]
    cmd += ["--jobs", "2", "--timeout", "600", "--only", *order]
    env = os.environ | {
        "JAX_COMPILATION_CACHE_DIR": str(cache),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    }
    proc = subprocess.run(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env
    )
    return out, proc


def _records(path: pathlib.Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_scripts_are_discovered():
    assert {"single_flight", "gradient_cost", "montecarlo_throughput"} <= set(SCRIPTS)
    assert not {"_common", "__main__", "report", "__init__"} & set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_smoke_run_prints_valid_records(smoke, name):
    out, proc = smoke
    records = _records(out)
    status = next(r for r in records if r["what"] == "suite")["scripts"][name]
    assert status["status"] == "ok", f"{name}: {status}\n{proc.stdout[-3000:]}"
    mine = [r for r in records if r.get("script") == name]
    assert mine and len(mine) == status["records"]
    for r in mine:
        assert isinstance(r["what"], str) and r["what"]
        assert {"jax", "cpus", "device"} <= set(r["machine"])
    what, fields = REQUIRED.get(name, (None, set()))
    if what is not None:
        checked = [r for r in mine if r["what"] == what]
        assert checked, f"{name}: no {what!r} record"
        for r in checked:
            assert fields <= set(r), f"{name}: missing {fields - set(r)}"
    if name == "montecarlo_throughput":  # the workers' path: a summary run in 2 processes
        (run,) = [r for r in mine if r["what"] == "montecarlo_summary"]
        assert run["workers"] == 2 and run["status"] == {"ok": 20}
        # Five chunks: each worker's first (its compile) left out, the rate from the others.
        assert len(run["steady_chunk_s"]) == 3 and run["steady_trajectories_per_s"] > 0
    if name == "campaign_costs":  # the reference and one variant, the same samples flown
        ref, other = [r for r in mine if r["what"] == "campaign_cost"]
        assert (ref["variant"], other["variant"]) == ("as_configured", "two_outputs")
        assert ref["ratio_median"] == 1.0 and other["ratio_median"] > 0
        # 2 processes x 2 rounds x 4 samples, each process's own median too
        assert ref["ok"] == other["ok"] == ref["samples"] == 16
        assert len(ref["process_ms_per_trajectory"]) == ref["processes"] == 2
    if name == "single_flight":  # the second process loads the flight's stored executable
        assert all(r["warm_cache"]["executable"] == "loaded" for r in mine)
        assert all(r["cold"]["executable"] == "compiled" for r in mine)
        assert all(r["warm_cache"]["xla_compile_s"] == 0.0 for r in mine)


def test_suite_record_and_exit_status(smoke):
    out, proc = smoke
    suite_record = _records(out)[-1]
    assert suite_record["what"] == "suite" and suite_record["mode"] == "smoke"
    assert "jax" in suite_record["versions"] and set(suite_record["scripts"]) == set(SCRIPTS)
    ok = all(s["status"] == "ok" for s in suite_record["scripts"].values())
    assert (proc.returncode == 0) == ok, proc.stdout[-3000:]


def test_report_from_smoke_results(smoke, tmp_path):
    out, _ = smoke
    readme = tmp_path / "README.md"
    text = (ROOT / "README.md").read_text()
    if report.START not in text:
        text += f"\n{report.START}\n(old table)\n{report.END}\n\nafter the markers\n"
    readme.write_text(text)
    docs = tmp_path / "docs"
    assert report.main([str(out), "--docs", str(docs), "--readme", str(readme)]) == 0
    md = (docs / "benchmarks.md").read_text()
    assert md.startswith("# Benchmarks") and "## Single flight" in md and "| nesc_06 |" in md
    assert (docs / "benchmarks_throughput.png").stat().st_size > 1000  # montecarlo chunk: a point
    new = readme.read_text()
    head, rest = new.split(report.START)
    table, tail = rest.split(report.END)
    assert head == text.split(report.START)[0] and tail == text.split(report.END)[1]
    assert "| benchmark | result |" in table and "single flight, nesc_06" in table
    assert "(old table)" not in table


def test_report_survives_missing_and_unknown_scripts(tmp_path):
    results = tmp_path / "r.jsonl"
    lines = [
        {
            "what": "rocketpy_compare_rocketpy",
            "script": "rocketpy_compare",
            "scenario": "x",
            "trajectories_per_s": 3.0,
            "machine": {"cpus": 2, "jax": "0"},
        },
        {"what": "work_precision", "script": "work_precision", "scenario": "y", "solver": "z"},
        {"what": "mystery_metric", "script": "mystery", "tolerance": 1e-6, "error": 2.0},
        {"what": "single_flight", "scenario": "nesc_06", "median_s": 0.002},  # fields missing
        {
            "what": "suite",
            "mode": "default",
            "started": "2026-12-13T07:00:00+00:00",
            "host": "h",
            "versions": {"jax": "0"},
            "scripts": {"scaling": {"status": "missing", "records": 0}},
        },
    ]
    results.write_text("\n".join(json.dumps(x) for x in lines) + "\nnot json\n")
    readme = tmp_path / "README.md"
    readme.write_text("no markers here\n")
    assert report.main([str(results), "--docs", str(tmp_path), "--readme", str(readme)]) == 0
    md = (tmp_path / "benchmarks.md").read_text()
    assert "| scaling | missing | 0 |" in md and "2026-12-13" in md
    assert "| y | z | - |" in md  # work_precision: fields it lacks are "-"
    assert "## mystery_metric" in md and "| 1.00e-06 | 2 |" in md  # unknown kind: generic table
    assert "| nesc_06 | - |" in md  # a missing field is "-", never a guess
    assert readme.read_text() == "no markers here\n"  # no markers: untouched
    assert (tmp_path / "benchmarks_throughput.png").exists()  # the RocketPy per-flight rate


def test_missing_script_fails_the_suite(tmp_path):
    out = tmp_path / "r.jsonl"
    assert suite.main(["--only", "no_such_benchmark", "--out", str(out), "--no-report"]) == 1
    status = _records(out)[-1]["scripts"]["no_such_benchmark"]
    assert status["status"] == "missing"


def test_a_failing_script_is_reported(tmp_path):
    def run(name, code, timeout=None):
        with open(tmp_path / f"{name}.jsonl", "w") as sink:
            return suite.run_script(name, [sys.executable, "-c", code], timeout, sink)

    status = run("failing", 'print(\'{"what": "x"}\'); raise SystemExit(3)')
    assert status["status"] == "failed" and status["returncode"] == 3 and status["records"] == 1
    status = run("silent", "pass")
    assert status["status"] == "failed" and status["records"] == 0  # exit 0 but no record
    assert run("slow", "import time; time.sleep(60)", timeout=1.0)["status"] == "timeout"


def test_default_full_and_smoke_command_lines():
    base = [sys.executable, "-m", "benchmarks.gradient_cost"]
    assert suite.command("gradient_cost", smoke=False) == base + suite.SUITE["gradient_cost"]
    assert suite.command("gradient_cost", smoke=False, full=True) == base  # its own defaults
    assert suite.command("gradient_cost", smoke=True) == base + ["--smoke"]
    assert set(suite.SUITE) == set(suite.EXPECTED)
    with pytest.raises(SystemExit):
        suite.main(["--smoke", "--full", "--list"])


def test_steady_rate_leaves_out_each_workers_first_chunk_and_a_short_last_one():
    from benchmarks.montecarlo_throughput import _steady_rate

    # Two workers' first chunks hold their compiles (30, 31 s); the last chunk is short.
    chunks = [(4, 30.0), (4, 1.0), (4, 31.0), (4, 0.5), (2, 0.2)]
    out = _steady_rate(chunks, 4, 2)
    assert out["steady_chunk_s"] == [0.5, 1.0]
    assert out["steady_trajectories_per_s"] == pytest.approx(2 * 8 / 1.5)
    # Fewer such chunks than workers, or times below the manifest's 1 ms rounding: no rate.
    assert _steady_rate(chunks[:3], 4, 2)["steady_trajectories_per_s"] is None
    assert (
        _steady_rate([(4, 5.0), (4, 5.1), (4, 0.0), (4, 0.0)], 4, 2)["steady_trajectories_per_s"]
        is None
    )


def test_campaign_cost_variants_change_one_thing_each():
    import launchjax
    from benchmarks.campaign_costs import ALL_VARIANTS, variant
    from benchmarks.montecarlo_throughput import SMOKE_CAMPAIGN

    falcon = launchjax.load_campaign("falcon9_ft")
    assert variant(falcon, "as_configured")[0] is falcon
    stop, _ = variant(falcon, "no_alpha_stop")
    assert falcon.limits.stop_on_alpha and not stop.limits.stop_on_alpha
    assert stop.limits.max_alpha == falcon.limits.max_alpha
    events, text = variant(falcon, "no_extra_events")
    assert [e.name for e in events.model.events] == ["ground_impact"] and "tower_clear" in text
    rows, _ = variant(falcon, "two_outputs")
    assert rows.ts.tolist() == [falcon.ts[0], falcon.ts[-1]]
    assert variant(falcon, "bosh3")[0].solver == "bosh3"
    looser = variant(falcon, "tolerance_x10")[0].tolerance
    assert looser.velocity == pytest.approx(10 * falcon.tolerance.velocity)
    # The NESC 06 drop has no loss-of-control stop and no non-terminal event: nothing to
    # leave out.
    drop = launchjax.load_campaign(SMOKE_CAMPAIGN)
    assert variant(drop, "no_alpha_stop") is None and variant(drop, "no_extra_events") is None
    assert set(ALL_VARIANTS) >= {"as_configured", "two_outputs"}
    with pytest.raises(ValueError, match="unknown variant"):
        variant(falcon, "faster")


def test_gradient_cost_pairs_each_gradient_with_the_loss_of_its_own_round():
    from benchmarks.gradient_cost import pooled

    def run(loss, reverse, compile_s):
        modes = {"loss": {"compile_s": compile_s, "s": loss}}
        modes["reverse"] = {"compile_s": 2 * compile_s, "s": reverse}
        return {"modes": modes, "peak_rss_mib": 100.0}

    # A slow process (all twice as slow) and a host that slowed down in a round (the third):
    # every pair is 3 x, although the medians of the times are 2 and 8 ms.
    runs = [
        run([1e-3, 1e-3, 4e-3], [3e-3, 3e-3, 12e-3], 10.0),
        run([2e-3, 2e-3], [6e-3, 6e-3], 1.0),
    ]
    r = pooled("c.toml", 10, 3, runs)
    assert r["reverse_over_loss"] == r["reverse_over_loss_min"] == r["reverse_over_loss_max"] == 3
    assert r["reverse_process_over_loss"] == [3, 3]
    assert r["loss_median_s"] == 2e-3 and r["reverse_median_s"] == 6e-3
    assert r["loss_min_s"] == 1e-3 and r["reverse_max_s"] == 12e-3
    assert r["loss_compile_s"] == 10.0 and r["reverse_process_compile_s"] == [20.0, 2.0]
    assert r["processes"] == 2 and r["repeats"] == 3


def test_scipy_ratio_takes_the_faster_batching():
    from benchmarks.scipy_compare import _ratios

    rows = [
        {"what": "scipy_compare_launchjax_single", "trajectories_per_s": 300.0},
        {"what": "scipy_compare_scipy", "method": "RK45", "trajectories_per_s": 2.0},
        *(
            {"what": f"scipy_compare_launchjax_{b}", "batching": b, "batch": 256}
            | {"trajectories_per_s": rate}
            for b, rate in (("vmap", 150.0), ("map", 450.0))
        ),
    ]
    r = _ratios("falcon9_ft", rows)
    assert r["ratios"]["RK45"] == {
        "single": 150.0,
        "vmap_256": 75.0,
        "map_256": 225.0,
        "best_batched": 225.0,
    }
    assert r["best_batched"] == "map_256" and r["target_met"]
    r = _ratios("falcon9_ft", rows[:3])  # vmap alone: 75 x, not met
    assert r["ratios"]["RK45"]["best_batched"] == 75.0 and not r["target_met"]
