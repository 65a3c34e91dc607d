"""Batches with per-run fields, linearisation at P*, basins against α, Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

import loiter
from loiter import ConfigError, Scenario, engine
from loiter.analysis.basin import BasinSpec
from loiter.analysis.linearize import linearize
from loiter.analysis.montecarlo import MonteCarloSpec
from loiter.batch import Batch
from loiter.observers import error_matrix
from loiter.sweep import run_sweep


def test_batch_equals_simulate_run_by_run():
    """The engine's batch path (no recording, per-run fields) gives simulate()'s metrics."""
    sc = Scenario().replace(**{"run.horizon": 300.0})
    xt0, yt0 = np.array([-5.0, 3.0, 0.5]), np.array([2.0, -4.0, 0.2])
    alphas = np.array([1.0, 3.0, 30.0])
    met, status = Batch(sc, xt0, yt0, fields={"observer.alpha": alphas}).run(early_stop=False)
    R = sc.loiter_radius
    for i in range(3):
        one = loiter.simulate(sc.replace(**{"observer.alpha": float(alphas[i]),
                                            "initial.position": [float(xt0[i] * R), float(yt0[i] * R)]}))
        j = engine.MET_FIELDS.index("final_radius_error")
        assert met[i, j] * R == pytest.approx(float(one.final_radius_error[0]), abs=1e-9)
        assert status[i] == int(one.status[0])


def test_batch_field_that_changes_structure_is_refused():
    sc = Scenario().replace(sensor={"rate": 10.0}, **{"run.horizon": 100.0})
    with pytest.raises(ConfigError, match=r"sensor\.rate: cannot vary per run"):
        Batch(sc, [0.0, 1.0, 2.0], [2.0, 2.0, 2.0], fields={"sensor.rate": [5.0, 10.0, 10.0]})
    with pytest.raises(ConfigError, match=r"vehicle\.speed: cannot vary per run"):
        Batch(sc, [0.0, 1.0, 2.0], [2.0, 2.0, 2.0], fields={"vehicle.speed": [20.0, 25.0, 25.0]})


def test_batch_noise_is_keyed_by_global_run_id():
    sc = Scenario().replace(sensor={"kind": "range", "rate": 5.0, "noise_std": 5.0}, **{"run.horizon": 200.0})
    xt0, yt0 = np.linspace(-5, 5, 6), np.linspace(3, -3, 6)
    met_all, _ = Batch(sc, xt0, yt0).run(early_stop=False)
    met_part, _ = Batch(sc, xt0[3:], yt0[3:], run_ids=np.arange(3, 6)).run(early_stop=False)
    np.testing.assert_array_equal(met_all[3:], met_part)


def test_linearisation_matches_the_error_matrix_and_finds_the_centre_manifold():
    ds = linearize(alphas=(0.1, 1.0, 3.0, 30.0))
    # docs/theory.md §3: slowest decay of M(u=1): 0.020, 0.207, 1.0, 0.067
    np.testing.assert_allclose(ds.error_rate.values, [0.0200, 0.2068, 1.0, 0.0669], atol=5e-4)
    for a in ds.alpha.values:
        ev = np.sort_complex(ds.eigenvalues.sel(alpha=a).values)
        m = np.linalg.eigvals(error_matrix(float(a), 1.0))
        # the error block's eigenvalues are among the coupled loop's (block triangular Jacobian)
        for lam in m:
            assert np.min(np.abs(ev - lam)) < 1e-5
    # the law of [3] is flat at the target: a 2-dimensional centre (±i)
    assert np.all(ds.centre_dim.values == 2)
    assert np.all(ds.smooth.values)


def test_linearisation_takes_other_observers_but_no_alpha_for_them():
    ds = linearize(Scenario().replace(observer={"kind": "state_feedback"}))
    assert ds.sizes["alpha"] == 1 and int(ds.centre_dim[0]) == 2
    with pytest.raises(ConfigError, match="luenberger"):
        linearize(Scenario().replace(observer={"kind": "state_feedback"}), alphas=(3.0,))


def test_basin_fraction_grows_with_alpha(tmp_path):
    """Theorem 1's numerical face on the paper's compact set [-10, 10]² (tolerance 15 % R,
    horizon 300 R/v): measured on this 9 x 9 grid 0.716, 0.741, 0.889, 1.0 for α = 0.1, 1, 3, 30
    (41 x 41, the `loiter basin` default: 0.819, 0.827, 0.945, 1.0)."""
    spec = BasinSpec(n=9, chunk_size=200)
    ds = run_sweep(spec, tmp_path)
    frac = ds.basin_fraction.values
    assert np.all(np.diff(frac) > 0), frac
    assert frac[-1] == 1.0
    assert ds.converged.shape == (4, 9, 9)


def test_documented_basin_numbers(tmp_path):
    """README: `loiter basin` defaults (41 x 41 starts in [-10, 10]², horizon 300 R/v, 15 % R)."""
    ds = run_sweep(BasinSpec(), tmp_path)
    np.testing.assert_allclose(ds.basin_fraction.values, [0.8192, 0.8269, 0.9447, 1.0], atol=1e-4)


def test_montecarlo_draws_are_deterministic_and_summarised(tmp_path):
    spec = MonteCarloSpec(runs=24, chunk_size=10, horizon_norm=150.0, tolerance=0.2,
                          scenario_toml=Scenario().replace(sensor={"kind": "range", "rate": 5.0}).to_toml(),
                          fields={"sensor.noise_std": {"dist": "uniform", "low": 0.0, "high": 3.0},
                                  "observer.alpha": {"dist": "choice", "values": [3.0, 30.0]}})
    a = run_sweep(spec, tmp_path / "a")
    b = run_sweep(spec, tmp_path / "b", max_chunks=1)
    assert b is None
    b = run_sweep(spec, tmp_path / "b")
    for v in a.variables:
        np.testing.assert_array_equal(a[v].values, b[v].values)
    assert set(np.unique(a["observer.alpha"].values)) <= {3.0, 30.0}
    assert 0.0 <= float(a.converged_fraction) <= 1.0
    assert a.settle_time_quantiles.shape == (3,)


def test_montecarlo_spec_is_validated():
    with pytest.raises(Exception, match="needs low, high|needs high"):
        MonteCarloSpec(fields={"sensor.noise_std": {"dist": "uniform", "low": 0.0}})
