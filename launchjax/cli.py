"""The `launchjax` command line: `run` a scenario, `validate` against NASA's check cases.

launchjax run [SCENARIO] [-o OUT]    fly a built-in scenario (by name) or a TOML file
launchjax validate [-o OUT]          NESC check cases vs the reference simulations
launchjax list                       the built-in scenarios
launchjax montecarlo CONFIG -n N     dispersed flights of a campaign (built-in or TOML)
launchjax tune CONFIG [-o OUT]       tune parameters by gradient (a campaign file with [tune])

`run` and `montecarlo` take `--params FILE`: tuned values written by `tune`.

Compiled programs are kept in JAX's persistent compilation cache (`launchjax.cache`:
~/.cache/launchjax/jax, or $LAUNCHJAX_CACHE_DIR; LAUNCHJAX_CACHE_DIR=off switches it off), so
a second run of the same scenario skips most of the compilation.
"""

from __future__ import annotations

import argparse
import importlib.resources
import json
import pathlib
import sys
import time

DEFAULT_SCENARIO = "falcon9_ft"
"""Scenario flown by `launchjax run` with no argument."""


def builtin_scenarios() -> dict[str, pathlib.Path]:
    """Built-in scenario name -> path of its TOML file."""
    return builtin_files("scenarios")


def builtin_files(folder: str) -> dict[str, pathlib.Path]:
    """Name -> path of the TOML files in launchjax/data/<folder>."""
    root = importlib.resources.files("launchjax") / "data" / folder
    return {
        p.name[: -len(".toml")]: pathlib.Path(str(p))
        for p in root.iterdir()
        if p.name.endswith(".toml")
    }


def _resolve(scenario: str) -> pathlib.Path:
    path = pathlib.Path(scenario)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise SystemExit(f"launchjax run: no such scenario file: {scenario}")
        return path
    known = builtin_scenarios()
    if scenario not in known:
        raise SystemExit(
            f"launchjax run: unknown scenario {scenario!r}; built-in: {', '.join(sorted(known))} "
            "(or give a path to a .toml file)"
        )
    return known[scenario]


def cmd_run(args) -> int:
    from launchjax.scenario import ScenarioError, load_scenario
    from launchjax.summary import format_summary, summarize

    path = _resolve(args.scenario or DEFAULT_SCENARIO)
    try:
        scenario = load_scenario(path)
        if args.params:
            scenario = _with_parameters(scenario, args.params)
    except (ScenarioError, ValueError) as err:
        print(f"launchjax run: {err}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    traj = scenario.simulate()
    traj.ts.block_until_ready()
    elapsed = time.perf_counter() - start
    summary = summarize(traj) | {"scenario": str(path), "wall_time_s": elapsed}
    stem = out / scenario.name
    traj.to_csv(stem.with_suffix(".csv"))
    traj.to_netcdf(stem.with_suffix(".nc"))
    stem.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    written = [f"{stem}.csv", f"{stem}.nc", f"{stem}.json"]
    if not args.no_plots:
        try:
            from launchjax.plots import flight_plots

            plots = flight_plots(traj, out / "plots", prefix=f"{scenario.name}_")
            written.append(f"{len(plots)} plots in {out / 'plots'}")
        except ImportError:
            written.append("no plots (matplotlib is not installed: pip install launchjax[plot])")
    print(f"scenario      {scenario.name}: {scenario.title}")
    print(format_summary(summary))
    print(f"run time      {elapsed:.2f} s (compilation included)")
    print("wrote         " + "\n              ".join(written))
    return 0 if summary["status"] in ("ok", "event") else 1


def _with_parameters(scenario, params_file):
    """The scenario with tuned values (`launchjax tune` output) applied and rebuilt."""
    import dataclasses

    from launchjax.montecarlo import FlightModel
    from launchjax.tuning import apply_parameters, load_parameters

    model = apply_parameters(FlightModel.from_scenario(scenario), load_parameters(params_file))
    vehicle, env, y0, events = model.build()
    return dataclasses.replace(scenario, vehicle=vehicle, env=env, y0=y0, events=events)


def cmd_tune(args) -> int:
    from launchjax.scenario import ScenarioError
    from launchjax.tuning import TuningError, save_parameters
    from launchjax.tuning_config import load_tuning

    try:
        tuner, options = load_tuning(args.config)
    except ScenarioError as err:
        print(f"launchjax tune: {err}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    try:
        result = tuner.run(options["steps"], options["optimizer"], progress=not args.quiet)
    except TuningError as err:
        print(f"launchjax tune: {err}", file=sys.stderr)
        return 1
    except ValueError as err:  # found as the loss is traced (e.g. a misspelt outcome)
        print(f"launchjax tune: {err}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    history = result["history"]
    grad_s = sorted(h["seconds"] for h in history[1:]) or [history[0]["seconds"]]
    save_parameters(
        out / "params.json",
        result["values"],
        loss=result["loss"],
        initial_loss=result["initial_loss"],
        steps=options["steps"],
        source=str(args.config),
    )
    with open(out / "history.csv", "w") as f:
        names = list(history[0]["values"])
        f.write("step,loss,grad_norm,seconds," + ",".join(names) + "\n")
        for h in history:
            vals = ",".join(f"{h['values'][n]:.12g}" for n in names)
            f.write(
                f"{h['step']},{h['loss']:.12g},{h['grad_norm']:.6g},{h['seconds']:.4f},{vals}\n"
            )
    print(f"loss          {result['initial_loss']:.6g} -> {result['loss']:.6g}")
    for name, value in result["values"].items():
        print(f"parameter     {name} = {value:.9g}")
    print(
        f"run time      {elapsed:.1f} s ({history[0]['seconds']:.1f} s first step, compilation "
        f"included; then {grad_s[len(grad_s) // 2] * 1e3:.1f} ms per gradient, median)"
    )
    print(f"wrote         {out / 'params.json'}\n              {out / 'history.csv'}")
    return 0


def cmd_list(args) -> int:
    from launchjax.scenario import load_scenario

    for name, path in sorted(builtin_scenarios().items()):
        print(f"{name:24s} {load_scenario(path).title}")
    return 0


def cmd_validate(args) -> int:
    from launchjax.validate import main as validate_main

    return validate_main(output=args.output, cases=args.cases, plots=not args.no_plots)


def cmd_montecarlo(args) -> int:
    from launchjax.montecarlo_config import builtin_campaigns, load_campaign
    from launchjax.montecarlo_report import format_report, report
    from launchjax.scenario import ScenarioError

    overrides = {} if args.seed is None else {"seed": args.seed}
    try:
        mc = load_campaign(args.config, **overrides)
        if args.params:
            from launchjax.tuning import apply_parameters, load_parameters

            mc.model = apply_parameters(mc.model, load_parameters(args.params))
            mc.config["parameters"] = load_parameters(args.params)
    except (ScenarioError, ValueError) as err:
        known = ", ".join(sorted(builtin_campaigns()))
        print(f"launchjax montecarlo: {err} (built-in campaigns: {known})", file=sys.stderr)
        return 2
    out = pathlib.Path(args.output)
    start = time.perf_counter()
    try:
        result = mc.run(
            args.n,
            out,
            chunk=args.chunk,
            resume=args.resume,
            progress=not args.quiet,
            workers=args.workers,
        )
    except (FileExistsError, ValueError) as err:
        print(f"launchjax montecarlo: {err}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    rep = report(result) | {
        "wall_time_s": elapsed,
        "compile_time_s": mc.compile_seconds.get(args.chunk),
    }
    (out / "statistics.json").write_text(json.dumps(rep, indent=1, default=float) + "\n")
    written = [str(out / "samples"), str(out / "manifest.json"), str(out / "statistics.json")]
    if not args.no_plots:
        try:
            from launchjax.plots import montecarlo_plots

            files = montecarlo_plots(result, out / "plots")
            written.append(f"{len(files)} plots in {out / 'plots'}")
        except ImportError:
            written.append("no plots (matplotlib is not installed: pip install launchjax[plot])")
    print(format_report(rep))
    compile_s = rep["compile_time_s"]
    compiled = (
        "nothing left to compute: every chunk was done"
        if compile_s is None
        else f"{compile_s:.1f} s of it compiling"
    )
    print(f"run time      {elapsed:.1f} s ({compiled})")
    print("wrote         " + "\n              ".join(written))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="launchjax", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a scenario and write its trajectory")
    run.add_argument(
        "scenario", nargs="?", help=f"built-in name or TOML path (default {DEFAULT_SCENARIO})"
    )
    run.add_argument("-o", "--output", default="out", help="output directory (default out/)")
    run.add_argument("--no-plots", action="store_true", help="skip the plots")
    run.add_argument("--params", default=None, help="tuned parameters (launchjax tune output)")
    run.set_defaults(func=cmd_run)
    val = sub.add_parser("validate", help="run the NESC check cases against the references")
    val.add_argument("-o", "--output", default="out/validate", help="output directory")
    val.add_argument("--cases", nargs="*", default=None, help="case ids, e.g. 01 06 (default all)")
    val.add_argument("--no-plots", action="store_true", help="skip the comparison plots")
    val.set_defaults(func=cmd_validate)
    lst = sub.add_parser("list", help="list the built-in scenarios")
    lst.set_defaults(func=cmd_list)
    mc = sub.add_parser("montecarlo", help="fly a campaign of dispersed flights")
    mc.add_argument("config", help="built-in campaign name (falcon9_ft) or TOML path")
    mc.add_argument("-n", type=int, required=True, help="number of samples")
    mc.add_argument("--seed", type=int, default=None, help="master seed (default the file's)")
    mc.add_argument("-o", "--output", default="out/montecarlo", help="output directory")
    mc.add_argument("--chunk", type=int, default=256, help="samples per compiled call")
    mc.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes flying the chunks (one per core is fastest; default 1)",
    )
    mc.add_argument("--resume", action="store_true", help="continue the run in the directory")
    mc.add_argument("--no-plots", action="store_true", help="skip the plots")
    mc.add_argument("--quiet", action="store_true", help="no progress bar")
    mc.add_argument("--params", default=None, help="tuned parameters (launchjax tune output)")
    mc.set_defaults(func=cmd_montecarlo)
    tune = sub.add_parser("tune", help="tune parameters by gradient (a file with [tune])")
    tune.add_argument("config", help="campaign TOML file with a [tune] table")
    tune.add_argument("-o", "--output", default="out/tune", help="output directory")
    tune.add_argument("--quiet", action="store_true", help="no per-step lines")
    tune.set_defaults(func=cmd_tune)
    args = parser.parse_args(argv)
    from launchjax.cache import enable_compilation_cache

    enable_compilation_cache()  # before the first compilation of the command
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
