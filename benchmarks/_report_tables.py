"""Tables of the benchmark report: formatting, and one markdown section per benchmark script.

Each section takes all the records of a results file and returns markdown lines (none when its
script left no records); a field a record lacks is shown as "-". `SECTIONS` is the order of the
report; `others` tabulates every kind of record no section knows, so new scripts appear too.
"""

from __future__ import annotations

import json
import math
import pathlib

SKIP = {"machine", "script", "what"}
"""Fields never shown in a generic table."""


def get(record: dict, key):
    """record[key] for a dotted key ("cold.lower_s"), a callable of the record, or None."""
    if callable(key):
        try:
            return key(record)
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            return None
    value = record
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def fmt(value) -> str:
    """A table cell: 3 significant digits (integers as they are), "-" for missing."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        magnitude = abs(value)
        if magnitude >= 100 or value == 0:
            return f"{value:.0f}"
        if magnitude >= 1e-3:
            return f"{value:.3g}"
        return f"{value:.2e}"
    if isinstance(value, dict | list):
        text = json.dumps(value, separators=(",", ":"), default=str)
        return text if len(text) <= 60 else text[:57] + "..."
    return str(value).replace("|", "/").replace("\n", " ")


def ms(key):
    def value(r):
        v = get(r, key)
        return None if v is None else 1e3 * v

    return value


def table(rows: list[dict], columns) -> list[str]:
    """A markdown table: columns are (header, key or callable)."""
    if not rows:
        return []
    lines = ["| " + " | ".join(h for h, _ in columns) + " |"]
    lines.append("| " + " | ".join("---" for _ in columns) + " |")
    for r in rows:
        lines.append("| " + " | ".join(fmt(get(r, k)) for _, k in columns) + " |")
    return lines + [""]


def generic_columns(rows: list[dict], limit: int = 12):
    """Scalar top-level fields of the rows, in order of first appearance."""
    keys = []
    for r in rows:
        for k, v in r.items():
            if k not in SKIP and k not in keys and not isinstance(v, dict | list):
                keys.append(k)
    return [(k, k) for k in keys[:limit]]


def batching_of(r: dict) -> str:
    """A batched record's batching; records without the field are vmapped (SciPy's comparison,
    and Monte Carlo records of the versions before the field)."""
    return str(r.get("batching", "vmap"))


def by_what(records, *whats) -> list[dict]:
    return [r for r in records if r["what"] in whats]


def rate(r: dict) -> float | None:
    """Flights per second of a record: `trajectories_per_s`, `flights_per_s`, or n / median_s."""
    for key in ("trajectories_per_s", "flights_per_s"):
        if isinstance(r.get(key), int | float) and r[key] > 0:
            return float(r[key])
    n, median = r.get("n"), r.get("median_s")
    if isinstance(n, int) and isinstance(median, int | float) and median > 0:
        return n / median
    return None


# --- sections -----------------------------------------------------------------------------


def single_flight(records) -> list[str]:
    rows = by_what(records, "single_flight")
    if not rows:
        return []
    columns = [
        ("scenario", "scenario"),
        ("solver", "solver"),
        ("steps", "solver_steps"),
        ("f evals", "vf_evals"),
        ("warm run [ms]", ms("median_s")),
        ("cold compile [s]", "compile_s"),
        ("trace+lower [s]", "cold.lower_s"),
        ("XLA [s]", "cold.xla_compile_s"),
        ("warm-cache compile [s]", "warm_cache_compile_s"),
        ("warm-cache first flight [s]", "warm_cache.first_flight_s"),
        ("cold start [s]", "cold.start_s"),
        ("warm-cache start [s]", "warm_cache_start_s"),
        ("status", "status"),
    ]
    targets = []
    for r in rows:
        for key, t in (r.get("targets") or {}).items():
            verdict = "met" if t.get("met") else "not met"
            targets.append(f"{r['scenario']}: {key} <= {fmt(t.get('target_s'))} s {verdict}")
    return [
        "## Single flight",
        "",
        "`benchmarks/single_flight.py`: compile (trace + lower, then XLA) in a fresh process "
        "with an empty persistent compilation cache, then in a second fresh process with the "
        "same cache; warm run time the median of repeated flights; start = process launch to "
        "the first flight's result (imports and lowering included).",
        "",
        *table(rows, columns),
        *(["Issue targets: " + "; ".join(targets) + ".", ""] if targets else []),
    ]


def gradient_cost(records) -> list[str]:
    rows = by_what(records, "gradient_cost")
    columns = [
        ("config", lambda r: pathlib.Path(r["config"]).stem),
        ("params", "n"),
        ("loss [ms]", ms("loss_median_s")),
        ("reverse [ms]", ms("reverse_median_s")),
        ("reverse / loss", "reverse_over_loss"),
        ("reverse / loss by process", lambda r: _each(r.get("reverse_process_over_loss"))),
        ("checkpointed [ms]", ms("checkpointed_median_s")),
        ("checkpointed / loss", "checkpointed_over_loss"),
        ("forward [ms]", ms("forward_median_s")),
        ("forward / loss", "forward_over_loss"),
        ("compile loss [s]", "loss_compile_s"),
        ("compile reverse [s]", "reverse_compile_s"),
        ("compile checkpointed [s]", "checkpointed_compile_s"),
        ("compile forward [s]", "forward_compile_s"),
        ("processes", "processes"),
        ("peak RSS [MiB]", "peak_rss_mib"),
    ]
    if not rows:
        return []
    return [
        "## Gradient cost",
        "",
        "`benchmarks/gradient_cost.py`: medians over paired rounds (the loss and each gradient "
        "in alternating order); a gradient's cost over the loss is the median of its ratios in "
        "the same round, pooled over the processes (each process's median beside it).",
        "",
        *table(rows, columns),
    ]


def _each(values) -> str | None:
    """'3.64, 3.36, 3.23' of a list of numbers (None without one)."""
    return None if not values else ", ".join(f"{v:.2f}" for v in values)


def montecarlo(records) -> list[str]:
    chunks = by_what(records, "montecarlo_chunk")
    summaries = by_what(records, "montecarlo_summary")
    if not chunks and not summaries:
        return []
    campaign = ("campaign", lambda r: pathlib.Path(str(r["campaign"])).stem)
    common = [
        ("compile [s]", "compile_s"),
        ("run [s]", "median_s"),
        ("flights/s", "trajectories_per_s"),
        ("ms/flight", "ms_per_trajectory"),
        ("peak RSS [MiB]", "peak_rss_mib"),
    ]
    return [
        "## Monte Carlo throughput",
        "",
        "`benchmarks/montecarlo_throughput.py`: one chunk flown repeatedly (chunk mode), or a "
        "whole run with its files (summary mode).",
        "",
        *table(chunks, [campaign, ("chunk", "chunk"), *common, ("ok", "ok")]),
        *table(
            summaries,
            [
                campaign,
                ("n", "n"),
                ("chunk", "chunk"),
                ("workers", "workers"),
                *common,
                ("steady flights/s", "steady_trajectories_per_s"),
            ],
        ),
    ]


def scaling(records) -> list[str]:
    batch = by_what(records, "scaling_batch")
    sizes = by_what(records, "scaling_mc_size")
    if not batch and not sizes:
        return []
    common = [
        ("compile [s]", "compile_s"),
        ("run [s]", "median_s"),
        ("flights/s", "trajectories_per_s"),
        ("peak RSS [MiB]", "peak_rss_mib"),
    ]
    return [
        "## Scaling",
        "",
        "`benchmarks/scaling.py`: throughput and memory vs batch size, and vs campaign size.",
        "",
        *table(
            batch,
            [
                ("scenario", "scenario"),
                ("batching", batching_of),
                ("batch", "batch"),
                *common,
            ],
        ),
        *table(sizes, [("scenario", "scenario"), ("n", "n"), ("chunk", "batch"), *common]),
    ]


def scipy_compare(records) -> list[str]:
    kinds = ("launchjax_single", "scipy", "launchjax_vmap", "launchjax_map")
    rows = by_what(records, *(f"scipy_compare_{k}" for k in kinds))
    ratios = by_what(records, "scipy_compare_ratio")
    if not rows and not ratios:
        return []
    columns = [
        ("scenario", "scenario"),
        ("solver", lambda r: r.get("method") or r["what"].removeprefix("scipy_compare_")),
        ("batch", lambda r: r.get("batch", r.get("n"))),
        ("flights/s", "trajectories_per_s"),
        ("run [ms]", ms("median_s")),
        ("compile [s]", "compile_s"),
        ("steps / f evals", lambda r: r.get("rhs_evals", r.get("solver_steps"))),
        ("position error vs reference [m]", "error_vs_reference.r_m"),
    ]
    ratio_rows = []
    for r in ratios:
        for method, values in (r.get("ratios") or {}).items():
            ratio_rows.append(
                {"scenario": r.get("scenario"), "method": method, **values}
                | {"target": r.get("target_ratio"), "met": r.get("target_met")}
            )
    ratio_columns = [
        ("scenario", "scenario"),
        ("vs", "method"),
        ("launchjax single / SciPy", "single"),
        ("best batched / SciPy", "best_batched"),
        ("target", "target"),
        ("met", "met"),
    ]
    return [
        "## Against SciPy",
        "",
        "`benchmarks/scipy_compare.py`: the same vector field integrated by "
        "`scipy.integrate.solve_ivp` per flight, and by launchjax single and batched "
        "(`vmap`: in lockstep; `map`: one after another in one program, as a Monte Carlo "
        "chunk).",
        "",
        *table(rows, columns),
        *table(ratio_rows, ratio_columns),
    ]


def _burnout_error(r: dict):
    keys = [k for k in r if k.startswith("error_burnout") and k.endswith("_altitude_m")]
    return r[keys[0]] if keys else None


def work_precision(records) -> list[str]:
    rows = by_what(records, "work_precision_reference", "work_precision")
    if not rows:
        return []
    columns = [
        ("scenario", "scenario"),
        ("solver", lambda r: r["solver"] + (" (reference)" if "reference" in r["what"] else "")),
        ("tolerance x default", "tolerance_scale"),
        ("steps", "solver_steps"),
        ("run [ms]", ms("median_s")),
        ("compile [s]", "compile_s"),
        ("position error [m]", "error_r_m"),
        ("velocity error [m/s]", "error_v_m_s"),
        ("burnout altitude error [m]", _burnout_error),
        ("status", "status"),
    ]
    return [
        "## Work-precision",
        "",
        "`benchmarks/work_precision.py`: final-state error against a Dopri8 reference vs cost, "
        "per solver and tolerance.",
        "",
        *table(rows, columns),
    ]


def rocketpy(records) -> list[str]:
    agreement = by_what(records, "rocketpy_agreement")
    costs = by_what(
        records,
        "rocketpy_flight",
        "launchjax_flight",
        "rocketpy_montecarlo",
        "launchjax_montecarlo",
    )
    ratios = by_what(records, "rocketpy_ratio")
    if not agreement and not costs and not ratios:
        return []
    rows = []
    for r in agreement:
        for q in r.get("launchjax") or {}:
            rows.append(
                {
                    "scenario": r.get("scenario"),
                    "quantity": q,
                    "launchjax": get(r, f"launchjax.{q}"),
                    "rocketpy": get(r, f"rocketpy.{q}"),
                    "difference": get(r, f"difference.{q}"),
                    "relative": get(r, f"relative_difference.{q}"),
                }
            )
    cost_columns = [
        ("what", "what"),
        ("scenario", "scenario"),
        ("n", "n"),
        ("chunk", "chunk"),
        ("compile [s]", "compile_s"),
        ("run [s]", "median_s"),
        ("flights/s", rate),
    ]
    return [
        "## Against RocketPy",
        "",
        "`benchmarks/rocketpy_compare.py`: the same rocket in both, agreement then cost.",
        "",
        *table(rows, [(k, k) for k in rows[0]] if rows else []),
        *table(costs, cost_columns),
        *table(ratios, generic_columns(ratios)),
    ]


def campaign_costs(records) -> list[str]:
    rows = by_what(records, "campaign_cost")
    if not rows:
        return []
    columns = [
        ("campaign", lambda r: pathlib.Path(str(r.get("campaign"))).stem),
        ("variant", "variant"),
        ("chunk", "chunk"),
        ("rounds", "rounds"),
        ("compile [s]", "compile_s"),
        ("ms/flight", "ms_per_trajectory"),
        ("time / as configured", "ratio_median"),
        ("min", "ratio_min"),
        ("max", "ratio_max"),
        ("processes", "processes"),
        (
            "ms/flight per process",
            lambda r: " / ".join(fmt(x) for x in r.get("process_ms_per_trajectory") or []),
        ),
        ("steps", "solver_steps_mean"),
        ("ok", "ok"),
        ("samples", "samples"),
        ("what", "description"),
    ]
    return [
        "## What the parts of a campaign cost",
        "",
        "`benchmarks/campaign_costs.py`: the campaign and variants of it with one thing "
        "changed, flown in alternating rounds of the same chunks in several fresh processes; "
        "the ratio is a variant's time over the campaign's in the same round (median over "
        "all rounds).",
        "",
        *table(rows, columns),
    ]


KNOWN = {
    "campaign_cost",
    "work_precision",
    "work_precision_reference",
    "rocketpy_agreement",
    "rocketpy_flight",
    "launchjax_flight",
    "rocketpy_montecarlo",
    "launchjax_montecarlo",
    "rocketpy_ratio",
    "single_flight",
    "gradient_cost",
    "montecarlo_chunk",
    "montecarlo_summary",
    "scaling_batch",
    "scaling_mc_size",
}


def others(records) -> list[str]:
    """Generic tables for every other kind of record, grouped by script and `what`."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        if r["what"] in KNOWN or r["what"] == "suite" or r["what"].startswith("scipy_compare"):
            continue
        groups.setdefault((r.get("script", "?"), r["what"]), []).append(r)
    lines = []
    for (script, what), rows in groups.items():
        lines += [f"## {what}", "", f"`benchmarks/{script}.py`.", ""]
        lines += table(rows, generic_columns(rows))
    return lines


SECTIONS = (
    single_flight,
    gradient_cost,
    montecarlo,
    scaling,
    scipy_compare,
    work_precision,
    rocketpy,
    campaign_costs,
    others,
)
