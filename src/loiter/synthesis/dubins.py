"""Independent check (a) of the synthesis: the Dubins distance to the loiter circle, minimised over
the merge angle.

:func:`min_time_dubins` minimises over the merge angle the Dubins distance to the loiter pose,
with the six Dubins words written here from circle geometry. Agreement with
:func:`loiter.synthesis.min_time`: max ``|ΔT| = 6.6e-13`` on 7500 points (3000 in ``[-8, 8]²``,
3000 in the disks, 1000 within about 0.05 of the target, 500 in ``[-50, 50]²``); 2000 points take
about 3 s, the closed form 2 ms.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import TWO_PI, _normalise

__all__ = ["min_time_dubins"]


def _mod2pi(a):
    return np.mod(a, TWO_PI)


def _dubins_length(x0, y0, x1, y1, th1, rho):
    """Shortest of the six Dubins words from ``(x0, y0, heading 0)`` to ``(x1, y1, th1)``, radius ``rho``.

    Written from circle geometry: a left (right) circle of a pose has its centre at distance ``rho``
    to the left (right) of the heading; CSC words join two circles by an outer (LSL, RSR) or inner
    (LSR, RSL) tangent, CCC words by a third circle tangent to both (both choices of it).
    """
    s1, c1 = np.sin(th1), np.cos(th1)
    lx0, ly0, rx0, ry0 = x0, y0 + rho, x0, y0 - rho
    lx1, ly1, rx1, ry1 = x1 - rho * s1, y1 + rho * c1, x1 + rho * s1, y1 - rho * c1
    best = np.full(np.shape(x1), np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        # LSL, RSR: outer tangents.
        psi = np.arctan2(ly1 - ly0, lx1 - lx0)
        best = np.minimum(best, rho * (_mod2pi(psi) + _mod2pi(th1 - psi)) + np.hypot(lx1 - lx0, ly1 - ly0))
        psi = np.arctan2(ry1 - ry0, rx1 - rx0)
        best = np.minimum(best, rho * (_mod2pi(-psi) + _mod2pi(psi - th1)) + np.hypot(rx1 - rx0, ry1 - ry0))
        # LSR, RSL: inner tangents (need centre distance >= 2 rho).
        for cx0, cy0, cx1, cy1, turn in ((lx0, ly0, rx1, ry1, 1.0), (rx0, ry0, lx1, ly1, -1.0)):
            dx, dy = cx1 - cx0, cy1 - cy0
            p = np.sqrt(dx * dx + dy * dy - 4.0 * rho * rho)
            psi = np.arctan2(dy, dx) + turn * np.arctan2(2.0 * rho, p)
            length = rho * (_mod2pi(turn * psi) + _mod2pi(turn * (psi - th1))) + p
            best = np.minimum(best, np.where(np.isfinite(length), length, np.inf))
        # RLR, LRL: middle circle tangent to both (need centre distance <= 4 rho).
        for cx0, cy0, cx1, cy1, turn in ((rx0, ry0, rx1, ry1, -1.0), (lx0, ly0, lx1, ly1, 1.0)):
            dx, dy = cx1 - cx0, cy1 - cy0
            d = np.hypot(dx, dy)
            h = np.sqrt(4.0 * rho * rho - 0.25 * d * d) / d
            for side in (1.0, -1.0):
                mx = 0.5 * (cx0 + cx1) - side * h * dy
                my = 0.5 * (cy0 + cy1) + side * h * dx
                h1 = np.arctan2(my - cy0, mx - cx0) + turn * math.pi / 2
                h2 = np.arctan2(cy1 - my, cx1 - mx) - turn * math.pi / 2
                length = rho * (_mod2pi(turn * h1) + _mod2pi(turn * (h1 - h2)) + _mod2pi(turn * (th1 - h2)))
                best = np.minimum(best, np.where(np.isfinite(length), length, np.inf))
    return best


def min_time_dubins(xt, yt, r=1.0, direction="ccw", *, n_phi=256, n_starts=4, iters=50, chunk=256):
    """Independent check (a): minimum over the merge angle of the Dubins distance to the loiter.

    In the world frame put the drone at ``(x~, y~)`` with heading 0 (so that eq. 3 is the identity)
    and the target at the origin; the loiter poses are ``(r cos φ, r sin φ, φ + π/2)``. The minimum
    time is ``min_φ D(φ)`` (speed 1) with ``D`` the Dubins distance (six words, :func:`_dubins_length`,
    turn radius ``r``), found by a scan of ``n_phi`` angles followed by golden-section refinement of
    the ``n_starts`` best local minima of the scan.

    Parameters
    ----------
    xt, yt : array_like
        Moving-frame position.
    r, direction
        As in :func:`loiter.synthesis.min_time` (CW by the mirror).
    n_phi, n_starts, iters : int
        Scan size, number of refined minima, golden-section steps (bracket shrinks by 0.618 each).
    chunk : int
        Points per vectorised batch (memory).

    Returns
    -------
    ndarray
        Minimum time, agreeing with :func:`loiter.synthesis.min_time` to about 1e-13 (module docstring).
    """
    x, y, shape, _ = _normalise(xt, yt, r, direction)
    x, y = r * x, r * y
    phi = np.arange(n_phi) * (TWO_PI / n_phi)
    out = np.empty(x.size)

    def length(px, py, ph):
        return _dubins_length(px, py, r * np.cos(ph), r * np.sin(ph), ph + math.pi / 2, r)

    k = (math.sqrt(5.0) - 1.0) / 2.0
    for start in range(0, x.size, chunk):
        px, py = x[start:start + chunk, None], y[start:start + chunk, None]
        f = length(px, py, phi[None, :])
        local = (f <= np.roll(f, 1, axis=1)) & (f <= np.roll(f, -1, axis=1))
        idx = np.argsort(np.where(local, f, np.inf), axis=1)[:, :n_starts]
        a, b = phi[idx] - TWO_PI / n_phi, phi[idx] + TWO_PI / n_phi
        c, d = b - k * (b - a), a + k * (b - a)
        fc, fd = length(px, py, c), length(px, py, d)
        best = np.minimum(np.take_along_axis(f, idx, axis=1), np.minimum(fc, fd))
        for _ in range(iters):
            left = fc < fd  # the minimum is in [a, d]: drop (d, b]; else in [c, b]: drop [a, c)
            a, b = np.where(left, a, c), np.where(left, d, b)
            keep, fkeep = np.where(left, c, d), np.where(left, fc, fd)  # surviving interior point
            new = np.where(left, b - k * (b - a), a + k * (b - a))
            fnew = length(px, py, new)
            c, fc = np.where(left, new, keep), np.where(left, fnew, fkeep)
            d, fd = np.where(left, keep, new), np.where(left, fkeep, fnew)
            best = np.minimum(best, fnew)
        out[start:start + chunk] = best.min(axis=1)
    return out.reshape(shape)
