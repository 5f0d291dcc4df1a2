"""Gradient cost: loss, reverse-mode and forward-mode gradient times vs number of parameters.

    python -m benchmarks.gradient_cost [--config TOML] [--params 1 4 10] [--repeats N]

The workload is a tuning file (default the built-in falcon9_ft crosswind problem: the
closed-loop 200 s Falcon 9 ascent with its loss terms). For each number of parameters n
(the first n of the list below, which extends the file's own parameters with more guidance
and controller leaves) it compiles and times, apart: the loss alone (one forward flight), the
reverse-mode gradient (checkpointed adjoint) and the forward-mode gradient (jacfwd), and
reports each gradient's cost relative to the loss. One JSON line per measurement, then a
table; peak RSS of the process after each measurement.
"""

from __future__ import annotations

import argparse
import resource

import jax.numpy as jnp

from benchmarks._common import compile_time, emit, time_calls
from launchjax.tuning import Parameter, Tuner
from launchjax.tuning_config import load_tuning

DEFAULT = "launchjax/data/tuning/falcon9_ft_crosswind.toml"
EXTRA = [
    Parameter("vehicle.command.guidance.kick_duration", "positive"),
    Parameter("vehicle.command.guidance.blend_duration", "positive"),
    Parameter("vehicle.command.zeta.values[0]", "positive"),
    Parameter("vehicle.command.zeta.values[1]", "positive"),
    Parameter("vehicle.command.omega_n_roll.values[0]", "positive"),
    Parameter("vehicle.command.zeta_roll.values[0]", "positive"),
    Parameter("vehicle.stages[0].engine.mass_flow", "positive"),
    Parameter("vehicle.payload_mass", "positive"),
]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(config: str, n: int, repeats: int) -> dict:
    base, _ = load_tuning(config)
    params = (list(base.params) + EXTRA)[:n]
    record = {"what": "gradient_cost", "config": config, "n": n}
    u = jnp.zeros(n)
    idx = base._indices(0)
    for mode in ("loss", "reverse", "forward"):
        tuner = Tuner(
            base.mc, params, base.terms, adjoint="forward" if mode == "forward" else "reverse"
        )
        fn = tuner._loss if mode == "loss" else tuner._grad
        t_compile, compiled = compile_time(fn, u, idx)
        compiled(u, idx)
        timing = time_calls(compiled, u, idx, repeats=repeats)
        record[f"{mode}_compile_s"] = t_compile
        record[f"{mode}_median_s"] = timing["median_s"]
        record[f"{mode}_min_s"] = timing["min_s"]
        record[f"{mode}_max_s"] = timing["max_s"]
    for mode in ("reverse", "forward"):
        record[f"{mode}_over_loss"] = record[f"{mode}_median_s"] / record["loss_median_s"]
    record["peak_rss_mib"] = _rss_mib()
    record["repeats"] = repeats
    return record


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=DEFAULT)
    parser.add_argument("--params", type=int, nargs="+", default=[1, 4, 10])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    rows = []
    for n in args.params:
        if not 1 <= n <= 4 + len(EXTRA):
            raise SystemExit(f"--params: each n must be in [1, {4 + len(EXTRA)}], got {n}")
        record = measure(args.config, n, args.repeats)
        emit(record)
        rows.append(record)
    print(
        f"\n{'n':>3s} {'loss [ms]':>10s} {'reverse [ms]':>13s} {'x loss':>7s} {'forward [ms]':>13s}"
        f" {'x loss':>7s} {'compile loss/rev/fwd [s]':>26s}"
    )
    for r in rows:
        print(
            f"{r['n']:3d} {1e3 * r['loss_median_s']:10.1f} {1e3 * r['reverse_median_s']:13.1f}"
            f" {r['reverse_over_loss']:7.2f} {1e3 * r['forward_median_s']:13.1f}"
            f" {r['forward_over_loss']:7.2f} {r['loss_compile_s']:8.1f}/"
            f"{r['reverse_compile_s']:.1f}/{r['forward_compile_s']:.1f}"
        )


if __name__ == "__main__":
    main()
