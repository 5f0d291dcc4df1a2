"""Monte Carlo: reproducible sampling, chunking, resume, failure handling, specs, orbit maths.

References are closed forms and independent checks, not the code's own earlier output:

- sampling is a pure function of (seed, index): chunk sizes 1, 7 and 64 and an interrupted
  and resumed run give identical tables; extending N keeps the first N; seeds differ;
- the draws follow the requested distributions (moments and correlation within sampling
  error, bounds of the truncated normal, occurrence frequency);
- a sample made to fail (NaN drag coefficient) is flagged `nonfinite`, excluded from the
  statistics, and the others equal their values in a batch without it;
- bad specs are rejected with the entry named;
- the impact point and orbit elements against an integrated vacuum flight and a circular
  orbit.

Flights here are a small ballistic body (one compiled program per chunk size, shared by the
tests through module fixtures); the Falcon 9 campaign is flown by the CLI test.
"""

from __future__ import annotations

import json
import types

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax as lj
from launchjax import orbit
from launchjax.cli import builtin_scenarios
from launchjax.dispersions import (
    Correlation,
    Dispersion,
    DispersionError,
    DispersionSet,
    LogNormal,
    Normal,
    Occurrence,
    TruncatedNormal,
    Uniform,
)
from launchjax.montecarlo import (
    FlightModel,
    Limits,
    MonteCarlo,
    MonteCarloResult,
    SampleStatus,
    _Store,
)

DEG = np.pi / 180.0


def _model(**initial):
    """A drag ball shot up and east; `initial`: more `initial_state` arguments."""
    env = lj.Environment.spherical()
    body = lj.RigidBody(mass=10.0, inertia=[1.0, 1.0, 1.0], aero=lj.ConstantDrag(0.3, 0.01))
    y0 = lj.initial_state(
        env,
        latitude=0.1,
        longitude=0.2,
        altitude=2000.0,
        mass=10.0,
        velocity_ned=[0.0, 150.0, -150.0],
        **initial,
    )
    return FlightModel(body, env, y0=y0, events=(lj.GroundImpact(),))


SPEC = [
    Dispersion("cd", "vehicle.aero.cd", Normal(0.05), mode="relative"),
    Dispersion("v_up", "y0.v_i[2]", Uniform(-5.0, 5.0)),
    # One sample in five has no drag coefficient at all: it must be flagged, not poison others.
    Dispersion(
        "broken", "vehicle.aero.cd", Occurrence(0.8, 1.0, 1.0, otherwise=np.nan), mode="factor"
    ),
]
N = 20


def _campaign():
    return MonteCarlo(
        _model(),
        DispersionSet(SPEC),
        t1=60.0,
        ts=np.linspace(0, 60, 61),
        seed=3,
        max_steps=512,
        history_channels=["altitude_m"],
        history_samples=5,
    )


@pytest.fixture(scope="module")
def mc():
    return _campaign()


@pytest.fixture(scope="module")
def reference(mc):
    """The campaign in one chunk of 64 (padded)."""
    return mc.run(N, chunk=64, progress=False).table


def _assert_same(a, b, exact=True):
    """Tables equal: bitwise, or (across batch widths) to round-off."""
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if exact or x.dtype.kind != "f":
            np.testing.assert_array_equal(x, y, err_msg=c)
        else:
            # The apogee of these near-degenerate (e ~ 1) conics amplifies round-off by
            # 1 / (1 - e); everything else agrees to 1e-12 or better.
            rtol = 1e-7 if c == "orbit_apogee_altitude_m" else 1e-10
            np.testing.assert_allclose(x, y, rtol=rtol, atol=1e-8, err_msg=c)


@pytest.mark.parametrize("chunk", [1, 7])
def test_results_do_not_depend_on_chunk_size(mc, reference, chunk):
    """Chunks of 1, 7 and 64 (padded) give the same samples. XLA vectorises different batch
    widths differently, so values may differ in the last bits (measured: 1e-13 relative)."""
    _assert_same(mc.run(N, chunk=chunk, progress=False).table, reference, exact=False)


def test_lockstep_batching_gives_the_same_samples(mc, reference):
    """batching="vmap" (the chunk flown as one vectorised flight) against the default one
    flight after another: the same samples, the broken ones flagged alike, to round-off."""
    lockstep = mc.replace(batching="vmap")
    assert mc.batching == "map" and lockstep.describe()["batching"] == "vmap"
    table = lockstep.run(N, chunk=7, progress=False).table
    np.testing.assert_array_equal(table["status"], reference["status"])
    ok = (reference["status"] == SampleStatus.ok.value).to_numpy()
    assert 0 < ok.sum() < N  # the broken samples' summaries are not values, so not compared
    _assert_same(table[ok], reference[ok], exact=False)
    with pytest.raises(ValueError, match=r"batching must be one of \['map', 'vmap'\]"):
        mc.replace(batching="pmap")


def test_worker_processes_give_the_same_samples_and_files(reference, tmp_path):
    """Two worker processes (each compiles the chunk's program itself) fly chunks of 7 into
    a directory: the samples are those of one process, whichever worker ends first."""
    campaign = _campaign()  # a fresh one: nothing compiled in this process
    on_disk = campaign.run(N, tmp_path / "run", chunk=7, progress=False, workers=2)
    assert campaign.compile_seconds[7] > 0  # reported from a worker's first chunk
    _assert_same(on_disk.table, reference, exact=False)
    _assert_same(campaign.run(N, chunk=7, progress=False).table, on_disk.table)  # same width


def test_a_chunk_program_is_stored_and_another_campaign_loads_it(monkeypatch):
    """While the compilation cache is on (conftest), a chunk's program and executable go to
    the program store, named by the campaign's digest; a new campaign of the same settings
    loads them and flies the same samples to the bit as one that traces and compiles."""
    from launchjax import programs

    def campaign():  # a step limit of its own: no other test (or test worker) has this program
        return _campaign().replace(max_steps=517)

    first = campaign()
    chunk = 4
    first.compiled(chunk)
    args = (first.model, jnp.zeros(chunk, dtype=jnp.uint32))
    key = programs.program_key(f"chunk:{first._digest()}", args, {})
    store = programs.store_dir()
    assert store is not None and (store / f"{key}.jaxexport").is_file()
    assert len(list(store.glob(f"{key}.*.xla"))) == 1  # its executable
    second = campaign()
    assert second._digest() == first._digest()
    assert isinstance(second.compiled(chunk), types.FunctionType)  # the stored program
    loaded = second.run_indices(np.arange(8), chunk)
    monkeypatch.setattr(programs, "store_dir", lambda: None)  # the store off: traced
    traced = campaign().run_indices(np.arange(8), chunk)
    assert loaded.keys() == traced.keys()
    for name in traced:
        np.testing.assert_array_equal(loaded[name], traced[name], err_msg=name)
    # The digest sees the settings and the dispersions; a class from outside launchjax and
    # its dependencies keeps the program out of the store.
    assert campaign().replace(seed=4)._digest() != first._digest()
    other = DispersionSet([*SPEC[:2], Dispersion("cd2", "vehicle.aero.cd", Normal(0.06))])
    assert campaign().replace(dispersions=other)._digest() != first._digest()

    class Mine:
        pass

    own = campaign().replace(config={"note": Mine()})
    assert own._digest() is None
    assert not isinstance(own.compiled(1), types.FunctionType)  # traced and compiled here


def test_workers_get_this_process_s_compilation_cache(monkeypatch):
    """A spawned worker starts with JAX's defaults: the parent's cache settings are handed to
    it (a cache switched on in code, as the launchjax command does, was off there)."""
    from launchjax import montecarlo

    settings = montecarlo._cache_settings()
    assert settings["jax_compilation_cache_dir"] == jax.config.jax_compilation_cache_dir
    updates = []
    monkeypatch.setattr(jax.config, "update", lambda name, value: updates.append((name, value)))
    montecarlo._worker_start(
        __import__("pickle").dumps(_campaign()), {**settings, "jax_compilation_cache_dir": "/x"}
    )
    assert ("jax_compilation_cache_dir", "/x") in updates
    assert isinstance(montecarlo._WORKER_CAMPAIGN, MonteCarlo)


def test_campaign_flies_and_flags_the_broken_samples(mc, reference):
    status = reference["status"].to_numpy()
    broken = np.isnan(reference["disp.broken"].to_numpy())
    assert 0 < broken.sum() < N
    np.testing.assert_array_equal(status[broken], SampleStatus.nonfinite)
    assert np.all(status[~broken] == SampleStatus.ok)
    # The good ones hit the ground (not a failure for a body without a launch site).
    assert np.all(np.isfinite(reference["event.ground_impact_s"][~broken]))


def test_final_values_and_peaks_are_at_the_end_of_the_flight(reference):
    # The ground impact ends each flight between two of the 1 s output times: the final
    # values are the impact state's (before: the last output row's, up to 1 s earlier, e.g.
    # tens of metres up), and q-bar, still rising at impact, peaks there.
    ok = reference["status"].to_numpy() == SampleStatus.ok
    t_hit = reference["event.ground_impact_s"].to_numpy()[ok]
    assert np.all(t_hit % 1.0 > 1e-6)  # between output times
    np.testing.assert_allclose(reference["final_altitude_m"].to_numpy()[ok], 0.0, atol=1e-6)
    np.testing.assert_allclose(reference["t_final_s"].to_numpy()[ok], t_hit, rtol=1e-12)
    np.testing.assert_allclose(reference["max_qbar_time_s"].to_numpy()[ok], t_hit, rtol=1e-12)


def test_a_failed_sample_leaves_the_others_unchanged_and_out_of_the_statistics(mc, reference):
    good = reference["index"].to_numpy()[reference["status"].to_numpy() == 0]
    alone = mc.run_indices(good[:7], chunk=7)  # a batch of good samples only
    ref = reference.set_index("index").loc[good[:7]]
    for c in ("cutoff_altitude_m", "event.ground_impact_s", "max_qbar_pa", "t_final_s"):
        np.testing.assert_allclose(alone[c], ref[c].to_numpy(), rtol=1e-10, atol=1e-8, err_msg=c)
    res = MonteCarloResult.from_columns(
        {c: reference[c].to_numpy() for c in reference.columns}, mc.ts, 0
    )
    stat = res.statistics(["max_qbar_pa"])["max_qbar_pa"]
    assert stat["n"] == len(good)
    assert np.isfinite(stat["mean"])
    assert res.failure_rate()["failures"] == N - len(good)


class _Killed(Exception):
    """Stands for the process being killed (SIGKILL leaves no chance to clean up either)."""


def test_killed_run_resumes_to_identical_results_and_extends(mc, reference, tmp_path, monkeypatch):
    out = tmp_path / "run"
    from launchjax import montecarlo

    real = montecarlo._Store.write
    calls = {"n": 0}

    def dying(self, *args):
        if calls["n"] == 2:
            raise _Killed  # killed while the third chunk is being written
        calls["n"] += 1
        real(self, *args)

    monkeypatch.setattr(montecarlo._Store, "write", dying)
    with pytest.raises(_Killed):
        mc.run(N, out, chunk=7, progress=False)
    monkeypatch.setattr(montecarlo._Store, "write", real)
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["chunks"]) == ["0", "1"]
    with pytest.raises(FileExistsError):
        mc.run(N, out, chunk=7, progress=False)
    with pytest.raises(ValueError, match="chunk"):
        mc.run(N, out, chunk=5, resume=True, progress=False)
    resumed = mc.run(N, out, chunk=7, resume=True, progress=False)
    uninterrupted = mc.run(N, chunk=7, progress=False).table
    _assert_same(resumed.table, uninterrupted)  # bitwise
    _assert_same(resumed.table, reference, exact=False)
    assert len(set(resumed.table["index"])) == N
    loaded = MonteCarloResult.load(out)
    _assert_same(loaded.table, uninterrupted)
    # Histories of the first 5 samples, on the output grid.
    h = loaded.histories
    np.testing.assert_array_equal(h["index"], np.arange(5))
    assert h["altitude_m"].shape == (5, 61)
    # Extending to 2N keeps the first N rows exactly.
    longer = mc.run(2 * N, out, chunk=7, resume=True, progress=False).table
    assert len(longer) == 2 * N
    _assert_same(longer.iloc[:N].reset_index(drop=True), uninterrupted)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["n"] == 2 * N and manifest["seed"] == 3
    assert {"jax", "diffrax", "machine"} <= set(manifest["versions"])


def test_changed_configuration_cannot_resume(tmp_path):
    model = _model()
    kw = dict(t1=60.0, ts=np.linspace(0, 60, 61), max_steps=512)
    spec = DispersionSet(SPEC[:1])
    a = MonteCarlo(model, spec, seed=1, **kw)

    _Store(tmp_path, a, 4, 4, resume=False)
    b = MonteCarlo(model, spec, seed=2, **kw)
    with pytest.raises(ValueError, match="configuration differs"):
        _Store(tmp_path, b, 4, 4, resume=True)
    # A changed nominal model, from Python (no file text in the configuration): refused
    # (before: accepted, mixing two campaigns' samples in one table).
    heavier = eqx.tree_at(lambda m: m.vehicle.mass, model, model.vehicle.mass * 1.001)
    with pytest.raises(ValueError, match="configuration differs"):
        _Store(tmp_path, MonteCarlo(heavier, spec, seed=1, **kw), 4, 4, resume=True)
    _Store(tmp_path, MonteCarlo(_model(), spec, seed=1, **kw), 4, 4, resume=True)  # the same


# --- sampling --------------------------------------------------------------------------


def _draws(spec, n, seed=0):
    model = _model()
    spec = DispersionSet(spec) if not isinstance(spec, DispersionSet) else spec
    spec.check(model)
    f = jax.jit(jax.vmap(lambda i: spec.draws(model, seed, i)))
    return {k: np.asarray(v) for k, v in f(jnp.arange(n, dtype=jnp.uint32)).items()}


MOMENT_SPEC = [
    Dispersion("normal", "vehicle.aero.cd", Normal(0.2, mean=1.0)),
    Dispersion("trunc", "vehicle.aero.area", TruncatedNormal(1.0, lo=-1.5, hi=0.5)),
    Dispersion("uniform", "vehicle.mass", Uniform(-2.0, 3.0)),
    Dispersion(
        "lognormal", "vehicle.massprops.inertia_b", LogNormal(0.3, median=2.0), mode="factor"
    ),
    Dispersion("occurs", "y0.m", Occurrence(0.3, 5.0, 7.0, otherwise=-1.0), mode="replace"),
    Dispersion("a", "y0.v_i[0]", Normal(1.0)),
    Dispersion("b", "y0.v_i[1]", Uniform(0.0, 1.0)),
    Dispersion("vec", "y0.w_b", Normal(1.0), per_element=True),
]
MOMENT_CORR = [Correlation(("a", "b"), ((1.0, 0.6), (0.6, 1.0)))]


@pytest.fixture(scope="module")
def many():
    return _draws(DispersionSet(MOMENT_SPEC, MOMENT_CORR), 40_000)


@pytest.mark.parametrize("name", ["normal", "trunc", "uniform", "lognormal"])
def test_draws_have_the_requested_mean_and_variance(many, name):
    dist = next(d.distribution for d in MOMENT_SPEC if d.name == name)
    mean, var = dist.moments()
    x = many[name]
    n = x.size
    # Mean within 4 standard errors; variance within 4 standard errors of the sample
    # variance (from the sample fourth moment).
    assert abs(x.mean() - mean) < 4 * np.sqrt(var / n)
    m4 = np.mean((x - x.mean()) ** 4)
    assert abs(x.var(ddof=1) - var) < 4 * np.sqrt((m4 - var**2) / n)


def test_truncated_uniform_occurrence_and_per_element_draws(many):
    assert many["trunc"].min() >= -1.5 and many["trunc"].max() <= 0.5
    assert many["uniform"].min() >= -2.0 and many["uniform"].max() <= 3.0
    occ = many["occurs"]
    happened = occ != -1.0
    p = happened.mean()
    assert abs(p - 0.3) < 4 * np.sqrt(0.3 * 0.7 / occ.size)
    assert occ[happened].min() >= 5.0 and occ[happened].max() <= 7.0
    assert abs(occ[happened].mean() - 6.0) < 0.02
    vec = many["vec"]
    assert vec.shape == (40_000, 3)
    c = np.corrcoef(vec.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.03)  # independent elements


@pytest.mark.parametrize(
    "lo, hi", [(-1.5, 0.5), (7.0, 20.0), (-20.0, -7.0), (7.9, 8.0), (2.0, 9.0)]
)
def test_truncated_normal_draws_follow_scipy_in_either_tail(lo, hi):
    from scipy.stats import kstest, truncnorm

    dist = TruncatedNormal(2.0, lo=3.0 + 2.0 * lo, hi=3.0 + 2.0 * hi, mean=3.0)
    z = jax.random.normal(jax.random.PRNGKey(5), (50_000,))
    x = np.asarray(dist.transform(z, None))
    assert np.all((x >= dist.lo) & (x <= dist.hi))
    # Continuous (before: [7, 20] sigma had draws at exactly hi, [7.9, 8] only 8 values) ...
    assert np.unique(x).size == x.size
    assert kstest(x, truncnorm(lo, hi, loc=3.0, scale=2.0).cdf).pvalue > 1e-3
    # ... and increasing with z, so that correlated draws keep their sign.
    order = np.argsort(np.asarray(z))
    assert np.all(np.diff(x[order]) >= 0)


def test_correlated_pair_follows_the_gaussian_copula(many):
    from scipy.stats import norm

    a, b = many["a"], many["b"]
    # b is uniform through Phi: its underlying normal has correlation 0.6 with a.
    z_b = norm.ppf(b)
    r = np.corrcoef(a, z_b)[0, 1]
    assert abs(r - 0.6) < 4 * (1 - 0.6**2) / np.sqrt(a.size)
    assert abs(b.mean() - 0.5) < 0.01


def test_a_ground_impact_fails_a_launch_vehicle_but_not_a_rocket_by_default():
    from types import SimpleNamespace

    from launchjax.montecarlo import Limits, _sample_status
    from launchjax.trajectory import FlightStatus

    traj = SimpleNamespace(
        status=jnp.asarray(FlightStatus.event),
        events={"ground_impact": SimpleNamespace(occurred=jnp.asarray(True))},
    )

    def status(name, **limits):
        model = FlightModel.from_scenario(lj.load_scenario(builtin_scenarios()[name]))
        return int(_sample_status(traj, model, Limits(**limits), 0.0, 0.0))

    assert status("falcon9_ft") == SampleStatus.ground_impact
    # A rail-launched rocket has a launch site too, and landing is how its flight ends
    # (before, a launch site meant "impact fails": every landing-dispersion sample failed).
    assert status("rocketpy_shared") == SampleStatus.ok
    assert status("rocketpy_shared", ground_impact_fails=True) == SampleStatus.ground_impact
    assert status("falcon9_ft", ground_impact_fails=False) == SampleStatus.ok


def test_requirement_counts_failures_and_nan_but_compares_infinite_values():
    # 2000 ok samples, 3 of them on unbound orbits (apogee +inf), 2 where the column does
    # not apply (NaN), and one failed sample: "apogee >= 400 km" fails 2 + 1 of them.
    apogee = np.full(2000, 5e5)
    apogee[:3], apogee[3:5] = np.inf, np.nan
    status = np.zeros(2001)
    status[-1] = SampleStatus.nonfinite
    res = MonteCarloResult.from_columns(
        {"index": np.arange(2001), "status": status, "apogee_m": np.append(apogee, np.nan)},
        ts=np.zeros(1),
        history_samples=0,
    )
    r = res.requirement("apogee_m", 4e5, side="lower")
    assert (r["n"], r["failures"]) == (2001, 3)  # before: +inf counted as a violation too
    assert res.requirement("apogee_m", 1e6, side="upper")["failures"] == 6


def test_sampling_is_a_function_of_seed_and_index_only():
    spec = MOMENT_SPEC[:3]
    a = _draws(spec, 50, seed=0)
    b = _draws(spec, 50, seed=0)
    c = _draws(spec, 50, seed=1)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
        assert not np.any(a[k] == c[k])
    # Adding an entry keeps the others' draws (per-entry keys).
    d = _draws(spec + [Dispersion("extra", "y0.m", Normal(1.0))], 50, seed=0)
    for k in a:
        np.testing.assert_array_equal(a[k], d[k])
    # Index 17 drawn alone equals index 17 of the batch (to the last bit or two: eager and
    # compiled code may fuse the transform's multiply-add differently).
    model = _model()
    one = DispersionSet(spec).check(model).draws(model, 0, 17)
    for k in a:
        assert float(one[k]) == pytest.approx(a[k][17], rel=1e-15, abs=0)


def test_apply_changes_exactly_the_named_leaves():
    model = _model()
    spec = DispersionSet(
        [
            Dispersion("shift", "y0.r_i[2]", Normal(1.0)),
            Dispersion(
                "scale", ("vehicle.aero.cd", "vehicle.aero.area"), Normal(0.1), mode="relative"
            ),
        ]
    ).check(model)
    draws = {"shift": jnp.asarray(2.5), "scale": jnp.asarray(0.2)}
    out = spec.apply(model, draws)
    assert float(out.y0.r_i[2]) == float(model.y0.r_i[2]) + 2.5
    assert float(out.y0.r_i[0]) == float(model.y0.r_i[0])
    assert float(out.vehicle.aero.cd) == pytest.approx(0.3 * 1.2, rel=1e-15)
    assert float(out.vehicle.aero.area) == pytest.approx(0.01 * 1.2, rel=1e-15)


@pytest.mark.parametrize(
    "spec, corr, match",
    [
        ([Dispersion("x", "vehicle.aero.cdd", Normal(0.1))], (), "has no field 'cdd'"),
        ([Dispersion("x", "vehicle.aero.cd", Normal(-0.1))], (), "sigma = -0.1 must be >= 0"),
        ([Dispersion("x", "y0.v_i[5]", Normal(0.1))], (), r"shape \(3,\), index \[5\]"),
        ([Dispersion("x", "vehicle.aero.cd", Uniform(2.0, 1.0))], (), "lo = 2.0 must be <= hi"),
        ([Dispersion("x", "vehicle.aero.cd", Normal(0.1), mode="scale")], (), "mode 'scale'"),
        ([Dispersion("x", "vehicle.aero.cd", LogNormal(0.1))], (), "use mode 'factor'"),
        ([Dispersion("x", "env.shape", Normal(0.1))], (), "not a float array"),
        (
            [
                Dispersion("x", "vehicle.aero.cd", Normal(0.1)),
                Dispersion("x", "vehicle.mass", Normal(0.1)),
            ],
            (),
            "names must be unique",
        ),
        (
            [
                Dispersion("a", "vehicle.aero.cd", Normal(0.1)),
                Dispersion("b", "vehicle.mass", Normal(0.1)),
                Dispersion("c", "vehicle.massprops.cg_b[0]", Normal(0.1)),
            ],
            [Correlation(("a", "b", "c"), ((1, 0.9, -0.9), (0.9, 1, 0.9), (-0.9, 0.9, 1)))],
            "not positive semi-definite",
        ),
        (
            [Dispersion("a", "vehicle.aero.cd", Normal(0.1))],
            [Correlation(("a", "zz"), ((1, 0), (0, 1)))],
            r"unknown dispersion names \['zz'\]",
        ),
        (
            [
                Dispersion("a", "vehicle.aero.cd", Normal(0.1)),
                Dispersion("b", "vehicle.mass", Normal(0.1)),
            ],
            [Correlation(("a", "b"), ((1, 0.5), (0.4, 1)))],
            "not symmetric",
        ),
    ],
)
def test_bad_specs_are_rejected_naming_the_entry(spec, corr, match):
    with pytest.raises(DispersionError, match=match) as err:
        DispersionSet(spec, corr).check(_model())
    assert "dispersions[" in str(err.value) or "correlations[" in str(err.value)


def test_a_dispersion_the_flight_never_reads_is_refused():
    # A rigid body flown from a given state starts with that state's mass: dispersing the
    # body's `mass` changed nothing (before: accepted, every sample the nominal flight).
    spec = DispersionSet([Dispersion("m", "vehicle.mass", Normal(0.1), mode="relative")])
    with pytest.raises(DispersionError, match=r"dispersions\[0\] 'm'.*not read.*disperse y0\.m"):
        MonteCarlo(_model(), spec, t1=1.0, ts=[0.0, 1.0])


def test_a_sample_without_positive_mass_is_not_flown():
    # Before: a start mass of -10 kg flew (its accelerations reversed) and came out ok.
    spec = DispersionSet([Dispersion("dm", "y0.m", Uniform(-20.0, 0.0))])
    mc = MonteCarlo(_model(), spec, t1=5.0, ts=np.linspace(0.0, 5.0, 6), max_steps=256)
    cols = mc.run_indices(np.arange(8), chunk=8)
    mass = 10.0 + cols["disp.dm"]
    assert 0 < np.count_nonzero(mass <= 0) < 8
    np.testing.assert_array_equal(cols["status"][mass <= 0], SampleStatus.invalid_start)
    np.testing.assert_array_equal(cols["status"][mass > 0], SampleStatus.ok)
    assert np.all(np.isfinite(cols["cutoff_altitude_m"][mass > 0]))


def test_bad_runner_arguments(mc):
    with pytest.raises(ValueError, match="n must be a positive integer"):
        mc.run(0, progress=False)
    with pytest.raises(ValueError, match="chunk must be a positive integer"):
        mc.run(4, chunk=0, progress=False)
    for workers in (0, 1.5, True):
        with pytest.raises(ValueError, match="workers must be a positive integer"):
            mc.run(4, progress=False, workers=workers)
    with pytest.raises(ValueError, match="history_channels"):
        MonteCarlo(
            _model(), DispersionSet([]), t1=1.0, ts=[0.0, 1.0], history_channels=["altitude_km"]
        )
    with pytest.raises(ValueError, match="seed"):
        MonteCarlo(_model(), DispersionSet([]), t1=1.0, ts=[0.0, 1.0], seed=-1)


# --- orbit maths ------------------------------------------------------------------------


def test_impact_point_matches_an_integrated_vacuum_flight():
    """A suborbital vacuum flight over a rotating sphere under point-mass gravity: the IIP
    from the state at t = 5 s equals where and when the integrated flight hits the ground."""
    radius = 6371e3
    env = lj.Environment(
        shape=lj.EllipsoidEarth.sphere(radius),
        omega=7.292115e-5,
        gravity=lj.PointMassGravity(3.986004418e14),
        atmosphere=lj.Vacuum(),
    )
    body = lj.RigidBody(mass=1.0, inertia=[1.0, 1.0, 1.0], aero=lj.NoAerodynamics())
    y0 = lj.initial_state(
        env,
        latitude=0.3,
        longitude=-1.0,
        altitude=50e3,
        mass=1.0,
        velocity_ned=[1200.0, 2500.0, -900.0],
    )
    traj = lj.simulate(
        body,
        env,
        y0,
        t1=2000.0,
        ts=jnp.array([0.0, 5.0]),
        tolerance=lj.Tolerance().scaled(1e-3),
        events=(lj.GroundImpact(),),
    )
    hit = traj.events["ground_impact"]
    assert bool(hit.occurred)
    y5 = jax.tree.map(lambda a: a[1], traj.ys)
    iip = orbit.impact_point(y5.r_i, y5.v_i, 5.0, 3.986004418e14, radius, env)
    assert bool(iip["impacts"])
    lat, lon, _ = env.geodetic(hit.t, hit.state.r_i)
    assert float(iip["time_s"]) == pytest.approx(float(hit.t), abs=1e-4)
    assert float(iip["latitude_rad"]) == pytest.approx(float(lat), abs=1e-8)
    assert float(iip["longitude_rad"]) == pytest.approx(float(lon), abs=1e-8)


@pytest.mark.parametrize("v_across", [0.0, 1e-3, 1.0, 300.0])
def test_apogee_and_impact_of_a_near_vertical_state_match_an_integrated_conic(v_across):
    """2 km/s up from 100 km over a non-rotating sphere, with 0 to 300 m/s across: the
    apogee and the impact (time and place) against scipy's two-body integration. (Through
    the true anomaly, straight up had an infinite apogee and no impact, and 1 mm/s across an
    impact 114 s late.)"""
    from scipy.integrate import solve_ivp

    mu, radius = 3.986004418e14, 6371e3
    r0 = np.array([radius + 100e3, 0.0, 0.0])
    v0 = np.array([2000.0, v_across, 0.0])

    def two_body(t, y):
        return np.concatenate([y[3:], -mu * y[:3] / np.linalg.norm(y[:3]) ** 3])

    def hit(t, y):
        return np.linalg.norm(y[:3]) - radius

    hit.terminal, hit.direction = True, -1
    ref = solve_ivp(
        two_body,
        (0, 5000),
        np.concatenate([r0, v0]),
        method="DOP853",
        rtol=1e-12,
        atol=1e-6,
        events=hit,
        dense_output=True,
    )
    t_hit, r_hit = ref.t_events[0][0], ref.y_events[0][0][:3]
    ts = np.linspace(0, t_hit, 20001)
    r_max = np.max(np.linalg.norm(ref.sol(ts)[:3], axis=0))
    el = orbit.elements(jnp.asarray(r0), jnp.asarray(v0), mu)
    assert float(el["apogee_radius_m"]) == pytest.approx(r_max, abs=1.0)
    env = lj.Environment.spherical(radius=radius, gravity=lj.PointMassGravity(mu))
    assert float(env.omega) == 0.0
    iip = orbit.impact_point(jnp.asarray(r0), jnp.asarray(v0), 0.0, mu, radius, env)
    assert bool(iip["impacts"])
    assert float(iip["time_s"]) == pytest.approx(t_hit, abs=1e-6)
    lat, lon, _ = env.shape.geodetic(jnp.asarray(r_hit))
    assert float(iip["latitude_rad"]) == pytest.approx(float(lat), abs=1e-9)
    assert float(iip["longitude_rad"]) == pytest.approx(float(lon), abs=1e-9)


def test_orbit_elements_of_circular_and_escaping_states():
    mu, r = 3.986004418e14, 7000e3
    v = np.sqrt(mu / r)
    inc = 0.4
    el = orbit.elements(
        jnp.array([r, 0, 0.0]), jnp.array([0, v * np.cos(inc), v * np.sin(inc)]), mu
    )
    assert float(el["eccentricity"]) < 1e-12
    assert float(el["semi_major_axis_m"]) == pytest.approx(r, rel=1e-12)
    assert float(el["inclination_rad"]) == pytest.approx(inc, abs=1e-12)
    assert float(el["perigee_radius_m"]) == pytest.approx(r, rel=1e-12)
    assert float(el["apogee_radius_m"]) == pytest.approx(r, rel=1e-12)
    # The circular orbit never hits a smaller sphere; an escaping state neither.
    env = lj.Environment.spherical()
    for speed in (v, 1.5 * v):
        iip = orbit.impact_point(
            jnp.array([r, 0, 0.0]), jnp.array([0, speed, 0.0]), 0.0, mu, 6371e3, env
        )
        assert not bool(iip["impacts"]) and np.isnan(float(iip["time_s"]))


def test_flight_model_rebuilds_a_consistent_launch():
    """Dispersing the launch azimuth turns the guidance plane with it; dispersing the
    propellant re-anchors the mass-properties interpolation."""
    sc = lj.load_scenario(builtin_scenarios()["falcon9_ft"])
    model = FlightModel.from_scenario(sc)
    model = eqx.tree_at(lambda m: m.site.azimuth, model, 60 * DEG)
    model = eqx.tree_at(lambda m: m.vehicle.stages[0].propellant_mass, model, 400e3)
    vehicle, env, y0, events = model.build()
    normal = np.asarray(vehicle.command.guidance.plane_normal_i)
    np.testing.assert_allclose(normal, np.asarray(model.site.plane_normal_i(env, 0.0)), atol=1e-15)
    mp = vehicle.stages[0].massprops
    assert float(mp.m_full) == pytest.approx(float(y0.m), rel=1e-15)
    assert float(mp.m_full - mp.m_empty) == pytest.approx(400e3, rel=1e-12)
    assert [e.name for e in events][0] == "tower_clear"


def test_incidence_limit_condition_weights_alpha_by_dynamic_pressure_and_phase():
    import types

    from launchjax.events import IncidenceLimit

    ev = IncidenceLimit(0.2, qbar_floor=5000.0, phases=(1, 3))

    def cond(alpha, qbar, phase):
        diag = types.SimpleNamespace(
            air=types.SimpleNamespace(alpha_total=jnp.asarray(alpha), qbar=jnp.asarray(qbar)),
            phase=jnp.asarray(phase),
        )
        return float(ev.condition(0.0, None, diag))

    # limit max(1 - alpha / limit, 1 - q-bar / floor): below zero when both are exceeded.
    assert cond(0.5, 8000.0, 1) == pytest.approx(0.2 * (1 - 8000.0 / 5000.0))  # fires
    assert cond(0.1, 8000.0, 1) == pytest.approx(0.2 * (1 - 0.1 / 0.2))  # within the limit
    # Below the floor no alpha_t fires it (before: alpha_t weighted by q-bar / floor did).
    assert cond(0.5, 2500.0, 3) == pytest.approx(0.2 * (1 - 2500.0 / 5000.0))
    assert cond(30.0, 4999.0, 3) > 0.0
    assert cond(3.0, 0.0, 1) == pytest.approx(0.2)  # on the pad: never
    assert cond(3.0, 8000.0, 2) == pytest.approx(0.2)  # coasting: not checked
    assert ev.terminal and ev.direction is False and ev.name == "loss_of_control"
    no_floor = IncidenceLimit(0.2, qbar_floor=0.0)
    diag = types.SimpleNamespace(
        air=types.SimpleNamespace(alpha_total=jnp.asarray(0.5), qbar=jnp.asarray(0.0)),
        phase=jnp.asarray(0),
    )
    assert float(no_floor.condition(0.0, None, diag)) == pytest.approx(0.2 - 0.5)


def test_the_incidence_status_is_the_same_stopped_or_not_and_its_peak_reaches_the_stop():
    """excessive_alpha means alpha_t above the limit while q-bar is above the floor, whether
    the event stops the flight (stop_on_alpha) or not; a stopped sample's max_alpha_rad is
    the limit it reached (the end of the flight counts)."""
    # The nose along the velocity: alpha_t grows to 2 rad as the path arcs over.
    model = _model(euler_ned=(np.pi / 2, np.pi / 4, 0.0))
    ts = np.linspace(0.0, 60.0, 61)

    def fly(max_steps=4096, **limits):
        mc = MonteCarlo(
            model, DispersionSet([]), t1=60.0, ts=ts, max_steps=max_steps, limits=Limits(**limits)
        )
        return mc.run_indices([0])

    # q-bar never reaches a 100 kPa floor (23.5 kPa at most): ok both ways (before: the
    # stopped flight was excessive_alpha at 27.4 s).
    for stop in (True, False):
        c = fly(max_alpha=0.2, alpha_qbar_floor=1e5, stop_on_alpha=stop)
        assert c["status"][0] == SampleStatus.ok and c["max_alpha_rad"][0] == 0.0, stop
    c = fly(max_alpha=0.05, alpha_qbar_floor=100.0)
    assert c["status"][0] == SampleStatus.excessive_alpha
    assert c["event.loss_of_control_s"][0] == pytest.approx(c["t_final_s"][0])
    assert c["max_alpha_rad"][0] == pytest.approx(0.05, rel=1e-9)  # (before: 0.034)
    # Flown on, the lost flight reaches the ground in 31 steps (39.9 s). Out of steps
    # before (20 and 30 steps: 26.0 and 38.9 s) it was flagged max_steps, though its rows
    # showed the loss of control (alpha_t 1.7 and 2.0 rad): it is the same outcome.
    for steps in (20, 30):
        c = fly(steps, max_alpha=0.05, alpha_qbar_floor=100.0, stop_on_alpha=False)
        assert c["solver_steps"][0] == steps and c["t_final_s"][0] < 39.0
        assert c["status"][0] == SampleStatus.excessive_alpha
        assert c["max_alpha_rad"][0] > 1.5


def test_replace_keeps_every_other_setting(mc):
    new = mc.replace(max_steps=256, history_samples=2)
    assert (new.max_steps, new.history_samples, mc.max_steps) == (256, 2, 512)
    for name in ("model", "dispersions", "t1", "seed", "solver", "tolerance", "limits", "config"):
        assert getattr(new, name) == getattr(mc, name), name
    assert new.step_control == mc.step_control == "integral"
    assert mc.replace(step_control="pi").describe()["step_control"] == "pi"
    with pytest.raises(ValueError, match="step_control must be one of"):
        mc.replace(step_control="p")
    assert np.array_equal(new.ts, mc.ts) and new.history_channels == mc.history_channels
    assert new._compiled == {}  # its own programs
    with pytest.raises(TypeError, match="unknown arguments \\['chunk'\\]"):
        mc.replace(chunk=4)


def test_another_nominal_model_reuses_the_compiled_program(mc):
    """run_indices(model=...) flies a model of the same structure (e.g. tuned values) through
    the program already compiled for the campaign, as a campaign of its own would."""
    other = eqx.tree_at(lambda m: m.vehicle.aero.cd, mc.model, jnp.asarray(0.4))
    chunk = 7
    mc.compiled(chunk)
    compiled = dict(mc._compiled)
    got = mc.run_indices(np.arange(chunk), chunk=chunk, model=other)
    assert mc._compiled == compiled  # nothing new compiled
    fresh = mc.replace(model=other).run_indices(np.arange(chunk), chunk=chunk)
    for c in ("event.ground_impact_s", "max_qbar_pa", "final_downrange_m"):
        np.testing.assert_allclose(got[c], fresh[c], rtol=1e-12, err_msg=c)
    base = mc.run_indices(np.arange(chunk), chunk=chunk)
    ok = base["status"] == 0  # (the campaign's broken samples fly neither model)
    assert ok.sum() >= 3 and np.all(got["final_downrange_m"][ok] != base["final_downrange_m"][ok])
    wrong = eqx.tree_at(lambda m: m.events, mc.model, (lj.GroundImpact(), lj.Apogee()))
    with pytest.raises(ValueError, match="structure of the campaign"):
        mc.run_indices([0], chunk=1, model=wrong)
