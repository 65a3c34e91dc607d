"""The guidance relative to the estimated target motion (loiter/guidance/relative.py): the target
acceleration's term of the constant-acceleration observer, checked on the relative kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loiter.dynamics import rotate
from loiter.guidance import relative
from loiter.observers import moving_target as mt


def _relative_path_curvature(theta, rate, w, a, h=1e-5):
    """The curvature ``ψ'/V`` of the path relative to the target at t = 0, from the world-frame
    relative velocity ``v_r(t) = e(θ + rate t) - (w + a t)`` by central differences of its direction."""
    def vr(t):
        th = theta + rate * t
        return np.array([math.cos(th) - w[0] - a[0] * t, math.sin(th) - w[1] - a[1] * t])

    psi = lambda t: math.atan2(vr(t)[1], vr(t)[0])  # noqa: E731
    dpsi = (psi(h) - psi(-h)) / (2.0 * h)
    return dpsi / float(np.hypot(*vr(0.0)))


def test_the_acceleration_term_holds_the_relative_path_curvature_the_law_asks_for():
    """For random headings, target velocities (|w| < 0.5), accelerations and curvatures κ, the turn
    rate ``V³κ/(1 - w~1)`` plus :func:`relative.acceleration_term` makes the relative path turn at
    exactly ``κ``; without the term a target acceleration bends it by ``(v_r × a)/V³``."""
    rng = np.random.default_rng(13)
    worst, worst_without = 0.0, 0.0
    for _ in range(200):
        theta = rng.uniform(-math.pi, math.pi)
        w = rng.uniform(-0.35, 0.35, 2)
        a = rng.uniform(-0.05, 0.05, 2)
        kappa = rng.uniform(-2.0, 2.0)
        w1, w2 = rotate(math.cos(theta), math.sin(theta), w[0], w[1])  # eq. (3): the drone's axes
        a1, a2 = rotate(math.cos(theta), math.sin(theta), a[0], a[1])
        _, _, _, f = relative.relative_frame(0.0, 0.0, w1, w2, 0.5)
        rate = f * kappa + relative.acceleration_term(w1, w2, a1, a2, 0.5, 1.0)
        worst = max(worst, abs(_relative_path_curvature(theta, rate, w, a) - kappa))
        worst_without = max(worst_without, abs(_relative_path_curvature(theta, f * kappa, w, a) - kappa))
    assert worst < 1e-7
    assert worst_without > 1e-2  # the term matters: the check can tell them apart


def test_the_acceleration_term_is_limited_and_zero_without_acceleration():
    assert relative.acceleration_term(0.2, -0.1, 0.0, 0.0, 0.5, 0.1) == 0.0
    # |a| beyond a_max is flown at a_max (the direction kept), |w| beyond w_max at w_max
    big = relative.acceleration_term(0.0, 0.0, 0.0, 1.0, 0.5, 0.1)
    assert big == pytest.approx(0.1)
    assert relative.acceleration_term(0.9, 0.0, 0.0, 0.05, 0.5, 1.0) == pytest.approx(0.05)
    assert relative.acceleration_term(0.0, 0.0, 0.0, 0.05, 0.5, 0.0) == 0.0


def test_only_the_acceleration_observer_flies_the_term():
    """The command of the engine's hook: the constant-acceleration observer adds the term from its
    state's ``(a~1, a~2)``; the constant-velocity observer's ``e[5], e[6]`` (``m``, ``s``) are not read."""
    p = np.zeros(16)
    p[mt.P_WMAX], p[mt.P_AMAX] = 0.5, 0.1
    lp = np.zeros(16)
    lp[2] = 1.83
    e = np.zeros(mt.n_total(11))
    e[3], e[4], e[5], e[6] = 0.1, 0.05, 0.01, 0.02
    e[0] = 1.0
    k, f = 0.9, 1.1
    cv = relative.relative_output(mt.MT_CV_BODY, p, e[:mt.n_total(7)], lp, k, f, 1.0, 0.0)
    ca = relative.relative_output(mt.MT_CA_BODY, p, e, lp, k, f, 1.0, 0.0)
    assert cv == pytest.approx(f * k, abs=1e-15)
    assert ca == pytest.approx(f * k + relative.acceleration_term(0.1, 0.05, 0.01, 0.02, 0.5, 0.1), abs=1e-15)
    assert ca != cv
