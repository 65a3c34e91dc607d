"""Target motion: fixed, constant velocity, a polyline of waypoints, or a circle (docs/theory.md §8).

The observer keeps the paper's fixed-target model; the target's motion enters only through the
measured range, as an unmodelled disturbance whose effect on the loiter is what we measure.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from ._config import Angle, Frozen, Length, Speed, Vector2, Velocity2
from ._jit import jit
from ._registry import ComponentKind, Registry, config_field
from .units import Normalisation

FIXED, CONSTANT_VELOCITY, WAYPOINTS, CIRCLE = 0, 1, 2, 3
MAX_WAYPOINTS = 64
N_PARAMS = 3 + 2 * MAX_WAYPOINTS


class FixedTarget(Frozen):
    """A target that does not move (the paper's case)."""

    kind: Literal["fixed"] = "fixed"
    position: Vector2 = (0.0, 0.0)

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        p[:2] = np.asarray(self.position) / norm.length
        return FIXED, p

    def speed(self) -> float:
        return 0.0


class ConstantVelocityTarget(Frozen):
    """A target moving in a straight line at constant velocity [m/s]."""

    kind: Literal["constant_velocity"] = "constant_velocity"
    position: Vector2 = (0.0, 0.0)
    velocity: Velocity2

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        p[:2] = np.asarray(self.position) / norm.length
        p[2:4] = np.asarray(self.velocity) / norm.speed
        return CONSTANT_VELOCITY, p

    def speed(self) -> float:
        return float(np.hypot(*self.velocity))


class WaypointTarget(Frozen):
    """A target moving along a polyline of waypoints [m] at a constant ground speed [m/s].

    With ``loop = true`` it returns to the first waypoint and starts again; otherwise it stops at
    the last one.
    """

    kind: Literal["waypoints"] = "waypoints"
    waypoints: list[Vector2] = Field(min_length=2, max_length=MAX_WAYPOINTS)
    speed_: Speed = Field(alias="speed", ge=0.0)
    loop: bool = False

    model_config = Frozen.model_config | {"populate_by_name": True}

    @field_validator("waypoints")
    @classmethod
    def _distinct(cls, v):
        pts = np.asarray(v)
        if np.any(np.hypot(*np.diff(pts, axis=0).T) == 0.0):
            raise ValueError("consecutive waypoints must differ")
        return v

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        pts = np.asarray(self.waypoints) / norm.length
        p[0], p[1], p[2] = len(pts), self.speed_ / norm.speed, float(self.loop)
        p[3 : 3 + pts.size] = pts.ravel()
        return WAYPOINTS, p

    def speed(self) -> float:
        return self.speed_


class CircleTarget(Frozen):
    """A target flying a circle of ``radius`` [m] about ``center`` at ``speed`` [m/s] (>0: CCW),
    starting at the angle ``phase`` [deg, from +x] on the circle."""

    kind: Literal["circle"] = "circle"
    center: Vector2 = (0.0, 0.0)
    radius: Length = Field(gt=0.0)
    speed_: Speed = Field(alias="speed")
    phase: Angle = 0.0

    model_config = Frozen.model_config | {"populate_by_name": True}

    def pack(self, norm: Normalisation) -> tuple[int, np.ndarray]:
        p = np.zeros(N_PARAMS)
        p[:2] = np.asarray(self.center) / norm.length
        p[2] = self.radius / norm.length
        p[3] = self.speed_ / norm.speed
        p[4] = self.phase
        return CIRCLE, p

    def speed(self) -> float:
        return abs(self.speed_)


@jit(inline="always")
def target_state(kind, p, t):
    """Target position and velocity ``(x, y, vx, vy)`` at normalised time ``t``."""
    if kind == FIXED:
        return p[0], p[1], 0.0, 0.0
    if kind == CONSTANT_VELOCITY:
        return p[0] + p[2] * t, p[1] + p[3] * t, p[2], p[3]
    if kind == CIRCLE:
        w = p[3] / p[2]
        ang = p[4] + w * t
        c, s = math.cos(ang), math.sin(ang)
        return p[0] + p[2] * c, p[1] + p[2] * s, -p[3] * s, p[3] * c
    # waypoints
    n = int(p[0])
    speed = p[1]
    loop = p[2] > 0.5
    nseg = n if loop else n - 1
    total = 0.0
    for j in range(nseg):
        k = (j + 1) % n
        total += math.hypot(p[3 + 2 * k] - p[3 + 2 * j], p[4 + 2 * k] - p[4 + 2 * j])
    arc = speed * t
    if loop:
        arc = arc % total
    elif arc >= total:
        return p[3 + 2 * (n - 1)], p[4 + 2 * (n - 1)], 0.0, 0.0
    for j in range(nseg):
        k = (j + 1) % n
        dx = p[3 + 2 * k] - p[3 + 2 * j]
        dy = p[4 + 2 * k] - p[4 + 2 * j]
        seg = math.hypot(dx, dy)
        if arc <= seg or j == nseg - 1:
            f = min(arc / seg, 1.0)
            return p[3 + 2 * j] + f * dx, p[4 + 2 * j] + f * dy, speed * dx / seg, speed * dy / seg
        arc -= seg
    return p[3], p[4], 0.0, 0.0


#: the target kinds: one contract each (kind, name, config with ``pack(norm) -> (kind, p)``, and
#: :func:`target_state`, the compiled function that serves them all)
TARGETS: Registry[ComponentKind] = Registry("target", tag="kind", functions=("function",),
                                            closed="target_state dispatches over them by hand")
TARGETS.add(ComponentKind(FIXED, "fixed", FixedTarget, target_state))
TARGETS.add(ComponentKind(CONSTANT_VELOCITY, "constant_velocity", ConstantVelocityTarget, target_state))
TARGETS.add(ComponentKind(WAYPOINTS, "waypoints", WaypointTarget, target_state))
TARGETS.add(ComponentKind(CIRCLE, "circle", CircleTarget, target_state))

#: the ``[target]`` section: the config of a registered target kind, chosen by its ``kind`` string
Target = config_field(TARGETS)
