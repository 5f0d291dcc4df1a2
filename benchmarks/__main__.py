"""Run the benchmark suite: every script in its own process, JSON lines into one results file.

    python -m benchmarks                     # the headline measurements (SUITE, ~16 min here)
    python -m benchmarks --full              # each script's own defaults: the whole sweeps
    python -m benchmarks --smoke             # each script at its smallest size (--smoke)
    python -m benchmarks --only single_flight scaling
    python -m benchmarks --list
    python -m benchmarks --out results.jsonl --no-report [--timeout S] [--jobs N]

A script is a module `benchmarks/NAME.py` (not `_common`, `__main__`, `report`) that prints
one JSON line per measurement, each with a `what` field (see `_common.emit`), and accepts
`--smoke`. Each runs as ``python -m benchmarks.NAME ARGS`` in a fresh interpreter (its output
is shown as it comes); its JSON lines are collected, with ``"script": NAME`` added, into
``benchmarks/results/<date>-<host>.jsonl`` (``...-smoke.jsonl`` for `--smoke`) or `--out`,
followed by one ``"what": "suite"`` line: date, host, versions, mode, and per script its
status (ok, failed, missing, timeout), exit code, wall time and number of records. A script
that is missing (one of `EXPECTED`, or named by `--only`), exits non-zero, times out or prints
no record is reported at the end and makes the exit status 1; the others still run.
`--jobs N` runs N scripts at a time (for `--smoke`: concurrent scripts disturb each other's
timings); `--timeout S` ends a script (and the processes it started) after S seconds.

Then `benchmarks.report` turns the file into `docs/benchmarks.md`, the README table between
its markers and `docs/benchmarks_throughput.png` (a `--smoke` run writes its report next to
the results file and leaves the README alone); `--no-report` skips it.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import importlib.metadata
import json
import os
import pathlib
import platform
import re
import signal
import subprocess
import sys
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
HERE = ROOT / "benchmarks"
RESULTS = HERE / "results"
NOT_SCRIPTS = {"__init__", "__main__", "_common", "report"}

EXPECTED = (
    "single_flight",
    "gradient_cost",
    "montecarlo_throughput",
    "scaling",
    "scipy_compare",
    "work_precision",
    "rocketpy_compare",
    "campaign_costs",
)
"""The issue's benchmark scripts, in the order the suite runs them (others found after)."""

SUITE = {
    "single_flight": ["nesc_06", "falcon9_ft", "--repeats", "20"],
    "gradient_cost": [
        *("--params", "10", "--modes", "loss", "reverse", "checkpointed"),
        *("--repeats", "10", "--processes", "3"),
    ],
    "montecarlo_throughput": [
        *("--chunks", "256", "--repeats", "2"),
        *("--summary", "2048", "--chunk", "256", "--workers", "2"),
    ],
    "scaling": [
        *("--only", "batch", "--scenarios", "nesc_06", "falcon9_ft"),
        *("--batches", "1", "256", "--repeats", "2"),
    ],
    "scipy_compare": ["--batches", "256", "--repeats", "5"],
    "work_precision": ["--solvers", "tsit5", "dopri8", "--scales", "1", "100", "--repeats", "2"],
    "rocketpy_compare": ["--chunks", "256", "--repeats", "2"],
    "campaign_costs": [
        *("--chunk", "64", "--rounds", "8", "--processes", "2"),
        *("--variants", "no_alpha_stop", "two_outputs", "bosh3"),
    ],
}
"""Arguments of the default run: the numbers of the README table (each of the issue's targets
once), 16 min 25 s measured on this 2-core machine alone (2026-12-25), most of it XLA
compilation. `--full` runs every script with its own defaults instead: batch sweeps 1 ...
4096, campaign sizes up to 10^4 (`python -m benchmarks.scaling --max-n 1000000` for 10^6),
gradient cost for 1, 4, 10 parameters in both modes, four solvers over six tolerances."""

VERSIONS = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "numpy", "scipy", "rocketpy")


def discover() -> list[str]:
    """Script names found in benchmarks/: `EXPECTED` ones first, then the rest by name."""
    found = {p.stem for p in HERE.glob("*.py") if p.stem not in NOT_SCRIPTS}
    found = {name for name in found if not name.startswith("_")}
    return [n for n in EXPECTED if n in found] + sorted(found - set(EXPECTED))


def versions() -> dict[str, str]:
    """Installed versions of the packages the numbers depend on (absent ones left out)."""
    out = {"python": platform.python_version()}
    for name in VERSIONS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    try:
        out["launchjax"] = importlib.metadata.version("launchjax")
    except importlib.metadata.PackageNotFoundError:
        pass
    return out


def host() -> str:
    """This machine's name, safe in a file name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", platform.node() or "host").strip("-") or "host"


def default_out(smoke: bool, today: datetime.date | None = None) -> pathlib.Path:
    today = today or datetime.date.today()
    return RESULTS / f"{today.isoformat()}-{host()}{'-smoke' if smoke else ''}.jsonl"


def parse_records(lines, script: str) -> list[dict]:
    """The JSON measurement lines (objects with a `what` field) among a script's output."""
    records = []
    for line in lines:
        line = line.strip()
        if not line.startswith("{"):
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(record, dict) and isinstance(record.get("what"), str):
            records.append({"script": script} | record)
    return records


def _kill_group(proc) -> None:
    """End the process group of `proc` (the script and the processes it started)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def command(name: str, smoke: bool, full: bool = False) -> list[str]:
    """The command line that runs script `name` at the suite's size."""
    args = ["--smoke"] if smoke else [] if full else SUITE.get(name, [])
    return [sys.executable, "-m", f"benchmarks.{name}", *args]


def run_script(name: str, cmd: list[str], timeout: float | None, sink, prefix: str = "") -> dict:
    """Run one script's command, echoing its output (each line after `prefix`) and writing its
    records to `sink` (a file, shared by threads: one line per write); its status."""
    print(f"\n=== {name}: {' '.join(cmd[1:])}", flush=True)
    start = time.perf_counter()
    lines = []
    status = "ok"
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        bufsize=1,
        start_new_session=True,  # its own process group: a timeout ends its children too
    )
    expired = threading.Event()

    def kill():
        expired.set()
        _kill_group(proc)

    timer = threading.Timer(timeout, kill) if timeout is not None else None
    if timer is not None:
        timer.start()
    try:
        for line in proc.stdout:
            print(prefix + line, end="", flush=True)
            lines.append(line)
            for record in parse_records([line], name):
                sink.write(json.dumps(record) + "\n")
                sink.flush()
        returncode = proc.wait()
    except KeyboardInterrupt:
        _kill_group(proc)
        raise
    finally:
        if timer is not None:
            timer.cancel()
    if expired.is_set():
        status = "timeout"
    wall = time.perf_counter() - start
    n = len(parse_records(lines, name))
    if status == "ok" and (returncode != 0 or n == 0):
        status = "failed"
    result = {"status": status, "returncode": returncode, "wall_s": wall, "records": n}
    if status != "ok":
        result["tail"] = "".join(lines[-20:])[-4000:]
    print(f"=== {name}: {status} ({n} records, {wall:.1f} s)", flush=True)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--smoke", action="store_true", help="every script at its smallest size")
    parser.add_argument("--full", action="store_true", help="every script at its own defaults")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these scripts")
    parser.add_argument("--list", action="store_true", help="list the scripts and exit")
    parser.add_argument("--out", type=pathlib.Path, help="results file (.jsonl)")
    parser.add_argument("--no-report", action="store_true", help="do not run benchmarks.report")
    parser.add_argument("--timeout", type=float, help="seconds allowed per script")
    parser.add_argument(
        "--jobs", type=int, default=1, help="scripts run at a time (> 1 disturbs the timings)"
    )
    args = parser.parse_args(argv)
    if args.smoke and args.full:
        parser.error("--smoke and --full exclude each other")
    scripts = discover()
    if args.list:
        for name in scripts:
            suite = " ".join(SUITE.get(name, [])) or "(its defaults)"
            print(f"{name:24s} default: {suite}; --full: its defaults; smoke: --smoke")
        for name in EXPECTED:
            if name not in scripts:
                print(f"{name:24s} MISSING")
        return 0
    wanted = args.only or list(dict.fromkeys([*EXPECTED, *scripts]))
    out = args.out or default_out(args.smoke)
    out.parent.mkdir(parents=True, exist_ok=True)
    started = datetime.datetime.now().astimezone()
    statuses = {}
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    with open(out, "w") as sink:
        for name in wanted:
            if name not in scripts:
                print(f"\n=== {name}: MISSING (no benchmarks/{name}.py)", flush=True)
                statuses[name] = {"status": "missing", "records": 0}
        present = [n for n in wanted if n in scripts]
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            futures = {
                name: pool.submit(
                    run_script,
                    name,
                    command(name, args.smoke, args.full),
                    args.timeout,
                    sink,
                    f"[{name}] " if args.jobs > 1 else "",
                )
                for name in present
            }
        statuses |= {name: futures[name].result() for name in present}
        statuses = {name: statuses[name] for name in wanted}
        suite = {
            "what": "suite",
            "script": "__main__",
            "mode": "smoke" if args.smoke else "full" if args.full else "default",
            "started": started.isoformat(timespec="seconds"),
            "finished": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            "host": platform.node(),
            "platform": platform.platform(),
            "versions": versions(),
            "command": " ".join(["python -m benchmarks", *(argv or sys.argv[1:])]),
            "scripts": statuses,
        }
        sink.write(json.dumps(suite) + "\n")
    bad = {n: s["status"] for n, s in statuses.items() if s["status"] != "ok"}
    print(f"\nresults       {out}")
    for name, s in statuses.items():
        wall = f", {s['wall_s']:.0f} s" if "wall_s" in s else ""
        print(f"  {name:24s} {s['status']:8s} {s['records']:3d} records{wall}")
    if not args.no_report:
        from benchmarks import report

        if args.smoke:
            stem = out.with_suffix("")
            report.main([str(out), "--docs", str(stem.parent), "--name", stem.name, "--no-readme"])
        else:
            report.main([str(out)])
    if bad:
        print(f"not ok: {', '.join(f'{n} ({s})' for n, s in bad.items())}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
