"""Linearisation through the engine's own derivative (loiter.analysis.linearize): the Jacobian against
the analytic eq.-8 matrix, every observer, a custom law, python-control's StateSpace, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import loiter
from loiter import Scenario
from loiter.analysis.linearize import linearization, linearize
from loiter.cli import main
from loiter.errors import ConfigError


def assert_spectrum(got, want, atol):
    """Equal multisets of eigenvalues up to ``atol`` (greedy matching; no ordering of near-ties)."""
    got, want = list(np.asarray(got, complex)), list(np.asarray(want, complex))
    assert len(got) == len(want)
    for w in want:
        k = int(np.argmin([abs(g - w) for g in got]))
        assert abs(got[k] - w) < atol, (w, got)
        got.pop(k)


def eq8_jacobian(alpha, du=(0.0, 0.0, 0.0)):
    """d/d(x~, y~, ẑ1, ẑ2, ẑ3) of eqs. (4) and (8) at P* (CCW: x~ = 0, y~ = -1, ẑ = (1, 0, -1), u = 1)
    for a law ``u(ẑ)`` with gradient ``du`` there, written out by hand."""
    g = np.asarray(du, float)
    J = np.zeros((5, 5))
    J[0, 1] = 1.0                       # x~' = u y~ + 1
    J[0, 2:] = -1.0 * g                 #   + y~ du
    J[1, 0] = -1.0                      # y~' = -u x~ (x~ du = 0)
    J[2, :] = [0.0, -2.0 * alpha, -alpha, 2.0, 0.0]  # ẑ1' = 2ẑ2 - α(ẑ1 - x~² - y~²)
    J[3, :] = [0.0, -4.0, -2.0, 0.0, 1.0]            # ẑ2' = u ẑ3 + 1 - 2(ẑ1 - x~² - y~²)
    J[3, 2:] += -1.0 * g                #   + ẑ3 du
    J[4, 3] = -1.0                      # ẑ3' = -u ẑ2 (ẑ2 du = 0)
    return J


@pytest.mark.parametrize("alpha", [0.3, 3.0, 30.0])
def test_jacobian_is_the_analytic_eq8_matrix(alpha):
    # the law of [3] is flat at the target (all its derivatives vanish there): du = 0. The
    # extrapolated central differences are accurate to ~1e-12 on entries of size <= 2 alpha; 1e-9
    # leaves room for the round-off of the largest entries
    lin = linearization(Scenario().replace(observer={"kind": "luenberger", "alpha": alpha}))
    assert lin.states == ("xt", "yt", "zhat1", "zhat2", "zhat3")
    assert lin.residual < 1e-14 and lin.smooth
    assert lin.error < 1e-9
    np.testing.assert_allclose(lin.A, eq8_jacobian(alpha), rtol=0, atol=1e-9)
    np.testing.assert_allclose(lin.blocks()["error"], loiter.observers.error_matrix(alpha, 1.0), atol=1e-9)
    # the wind along the heading pushes x~, to the left y~ (eq. 4 with the air moving)
    np.testing.assert_allclose(lin.B, np.r_[np.eye(2), np.zeros((3, 2))], atol=1e-9)


def test_a_custom_law_with_a_gradient():
    law = loiter.CustomLaw(lambda z1, z2, z3: 1.0 + 0.5 * z2 + 0.25 * (z1 - 1.0), name="affine")
    sc = Scenario().replace(observer={"kind": "luenberger", "alpha": 3.0})
    # loiter radius = the minimum turn radius: u* = 1 is the turn limit, the law is cut there
    cut = linearization(sc, guidance=law)
    assert not cut.smooth and cut.command == pytest.approx(cut.turn_limit, rel=1e-12)
    # a loiter radius of twice the minimum turn radius leaves the law room (umax = 2 normalised)
    wide = sc.replace(guidance={"law": "smooth", "radius": 2.0 * sc.vehicle.speed / sc.vehicle.max_turn_rate})
    lin = linearization(wide, guidance=law)
    assert lin.smooth and lin.residual < 1e-14
    np.testing.assert_allclose(lin.A, eq8_jacobian(3.0, (0.25, 0.5, 0.0)), rtol=0, atol=1e-9)


def test_sweep_dataset_keeps_the_paper_numbers_and_holds_the_jacobian():
    ds = linearize(alphas=(0.1, 3.0))
    np.testing.assert_allclose(ds.error_rate.values, [0.0200, 1.0], atol=5e-4)
    assert ds.jacobian.shape == (2, 5, 5) and list(ds.row.values) == ["xt", "yt", "zhat1", "zhat2", "zhat3"]
    np.testing.assert_allclose(ds.jacobian.sel(alpha=3.0).values, eq8_jacobian(3.0), atol=1e-9)
    assert np.all(ds.centre_dim.values == 2)


@pytest.mark.parametrize("floor", [0.0, 0.01])
def test_kalman_like_gain_states_relax_to_the_stationary_information_matrix(floor):
    theta = 1.0
    lin = linearization(Scenario().replace(observer={"kind": "kalman_like", "theta": theta, "floor": floor}))
    assert len(lin.states) == 11 and lin.residual < 1e-10 and lin.smooth
    b = lin.blocks()
    # S' = -θS - A(u)ᵀS - SA(u) + CᵀC + c I is linear in S: eigenvalues -θ, -θ ± iu, -θ ± 2iu (u = 1)
    assert_spectrum(np.linalg.eigvals(b["gain"]), [-1, -1, -1 - 1j, -1 + 1j, -1 - 2j, -1 + 2j], 1e-8)
    err = np.linalg.eigvals(b["error"])
    if floor == 0.0:  # the textbook observer: error eigenvalues exactly -θ and -θ ± iu
        assert_spectrum(err, [-1, -1 - 1j, -1 + 1j], 1e-7)
    else:  # the information floor costs a little of the rate
        assert 0.9 < -err.real.max() < theta
    # the block split accounts for every eigenvalue of the loop
    ev = lin.eigenvalues()
    parts = np.concatenate([np.linalg.eigvals(b[k]) for k in ("feedback", "error", "gain")])
    assert all(np.min(np.abs(parts - z)) < 1e-6 for z in ev)


def test_ekf_and_state_feedback_and_the_differentiator():
    ekf = linearization(Scenario().replace(observer={"kind": "ekf"}))
    assert len(ekf.states) == 11 and ekf.residual < 1e-10 and ekf.smooth
    assert np.sum(np.abs(ekf.eigenvalues().real) < 1e-7) == 2  # the law's centre, the rest decays
    assert np.all(ekf.eigenvalues().real < 1e-7)
    sf = linearization(Scenario().replace(observer={"kind": "state_feedback"}))
    np.testing.assert_allclose(sf.A, [[0.0, 1.0], [-1.0, 0.0]], atol=1e-9)
    diff = linearization(Scenario().replace(observer={"kind": "differentiator"}))
    assert not diff.smooth  # super-twisting is not Lipschitz at zero error


def test_turn_lag_adds_the_flown_rate_as_a_state():
    sc = Scenario().replace(observer={"kind": "luenberger", "alpha": 3.0}, **{"vehicle.turn_time_constant": 2.0})
    lin = linearization(sc)
    assert lin.states[:3] == ("xt", "yt", "w") and lin.residual < 1e-12
    tau_n = 2.0 / sc.normalisation().time
    assert lin.A[2, 2] == pytest.approx(-1.0 / tau_n, rel=1e-9)


def test_statespace():
    control = pytest.importorskip("control")
    lin = linearization(Scenario().replace(observer={"kind": "luenberger", "alpha": 3.0}))
    ss = lin.to_statespace()
    assert isinstance(ss, control.StateSpace)
    np.testing.assert_array_equal(ss.A, lin.A)
    assert ss.ninputs == 2 and ss.noutputs == 5
    assert_spectrum(ss.poles(), lin.eigenvalues(), 1e-9)


def test_refuses_what_has_no_equilibrium_and_alpha_for_other_observers():
    with pytest.raises(ConfigError, match="target.kind"):
        linearization(Scenario().replace(target={"kind": "constant_velocity", "position": [0, 0], "velocity": [1, 0]}))
    with pytest.raises(ConfigError, match="wind"):
        linearization(Scenario().replace(wind={"velocity": [1.0, 0.0]}))
    with pytest.raises(ConfigError, match="alpha"):
        linearize(Scenario().replace(observer={"kind": "ekf"}), alphas=(3.0,))


def test_cli_linearizes_every_observer(tmp_path):
    (tmp_path / "kl.toml").write_text('[observer]\nkind = "kalman_like"\n')
    res = CliRunner().invoke(main, ["linearize", str(tmp_path / "kl.toml"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert "observer 'kalman_like'" in res.output
    import xarray as xr

    with xr.open_dataset(tmp_path / "o" / "linearize.nc") as ds:
        assert ds.jacobian.shape == (1, 11, 11) and np.isfinite(ds.jacobian.values).all()
    res = CliRunner().invoke(main, ["linearize", str(tmp_path / "kl.toml"), "--alpha", "3"])
    assert res.exit_code == 2 and "error: alpha" in res.output and "Traceback" not in res.output
