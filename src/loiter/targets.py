"""Target motion: fixed, constant velocity, a polyline of waypoints, or a circle (docs/theory.md §8).

The observer keeps the paper's fixed-target model; the target's motion enters only through the
measured range, as an unmodelled disturbance whose effect on the loiter is what we measure.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from numba.extending import overload

from . import _jit
from ._config import Angle, Frozen, Length, Speed, Vector2, Velocity2
from ._jit import jit
from ._registry import DISPATCH_JIT_OPTIONS, ComponentKind, Dispatch, Registry, config_field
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


# --- each kind's motion: compiled ``state(p, t) -> (x, y, vx, vy)`` of its packed row and the time --

@jit
def fixed_state(p, t):
    """A fixed target: its position, at rest."""
    return p[0], p[1], 0.0, 0.0


@jit
def constant_velocity_state(p, t):
    """Straight and level: ``position + velocity t``."""
    return p[0] + p[2] * t, p[1] + p[3] * t, p[2], p[3]


@jit
def circle_state(p, t):
    """On a circle of radius ``p[2]`` about ``(p[0], p[1])`` at speed ``p[3]`` (signed: CCW > 0),
    from the angle ``p[4]``."""
    w = p[3] / p[2]
    ang = p[4] + w * t
    c, s = math.cos(ang), math.sin(ang)
    return p[0] + p[2] * c, p[1] + p[2] * s, -p[3] * s, p[3] * c


@jit
def waypoints_state(p, t):
    """Along the polyline of ``p[0]`` waypoints at speed ``p[1]``, closed if ``p[2]`` > 0.5 (then
    round and round), else stopping at the last waypoint."""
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


# --- the contract, the registry and the engine's dispatch generated from it -----------------------

#: the target kinds: a contract each (``kind``, ``name``, its config class with
#: ``pack(norm) -> (kind, p)``, a row of :data:`N_PARAMS` numbers, and ``function``: its compiled
#: ``state(p, t) -> (x, y, vx, vy)``, normalised). A kind registered from outside the package with
#: :func:`register` is flown like a built-in one (docs/theory.md §12).
TARGETS: Registry[ComponentKind] = Registry("target", tag="kind", functions=("function",))


def register(entry: ComponentKind) -> ComponentKind:
    """Add a target kind to the engine's dispatch and to the scenario's ``[target]`` section (a
    ``ValueError`` for a kind or name taken; a ``RuntimeError`` once the dispatch was compiled)."""
    if not callable(entry.function):
        raise ValueError(f"target {entry.name!r}: function must be a compiled state(p, t) -> (x, y, vx, vy)")
    return TARGETS.add(entry)


register(ComponentKind(FIXED, "fixed", FixedTarget, fixed_state))
register(ComponentKind(CONSTANT_VELOCITY, "constant_velocity", ConstantVelocityTarget, constant_velocity_state))
register(ComponentKind(WAYPOINTS, "waypoints", WaypointTarget, waypoints_state))
register(ComponentKind(CIRCLE, "circle", CircleTarget, circle_state))


def target_state(kind, p, t):
    """Target position and velocity ``(x, y, vx, vy)`` at normalised time ``t`` (NaN for an
    unknown kind); compiled, a dispatch generated over the registered kinds."""
    return _DISPATCH.plain()(kind, p, t)


_DISPATCH = Dispatch(TARGETS, "target_state", "kind, p, t",
                     lambda e, bind: f"return {bind(f'state_{e.kind}', e.function)}(p, t)",
                     "nan, nan, nan, nan", {"nan": math.nan}, label="loiter.targets.target_state")
TARGETS.freeze_when(lambda: _DISPATCH.generated or _jit.engine_compiled())


@overload(target_state, jit_options=DISPATCH_JIT_OPTIONS, prefer_literal=True)
def _target_state(kind, p, t):
    return _DISPATCH.compiled_body(kind=kind)


#: the ``[target]`` section: the config of a registered target kind, chosen by its ``kind`` string
Target = config_field(TARGETS)
