"""Monte Carlo: scenario fields drawn from distributions, starts drawn from a box, flown in chunks.

Any scalar field whose packed form is affine (see :mod:`loiter.batch`) can be drawn per run: noise
levels, dropout and outlier fractions, latency (integer choices), observer gains, law parameters,
target and wind velocity components. The draws are a deterministic function of the spec's seed,
made once for all runs, so chunks, resumes and Dask runs see the same table. The result holds the
per-run draws, status, convergence time and steady radius error, and their quantiles.

A spec is checked before anything runs. Every distribution's support must lie inside the range the
scenario model allows its field (the ``ge``/``gt``/``le``/``lt`` constraints of the field's
pydantic model, and whole numbers for an integer field): ``uniform`` covers ``[low, high]``,
``choice`` its values, ``lognormal`` ``(0, inf)`` and ``normal`` the whole line. An unbounded
distribution on a bounded field is refused with the reason, unless it is truncated: ``normal`` and
``lognormal`` accept ``low`` and/or ``high``, and then draw from the distribution conditioned on
``[low, high]`` (:func:`scipy.stats.truncnorm`, in log space for ``lognormal``). Then
:meth:`MonteCarloSpec.check` (called by :func:`loiter.sweep.run_sweep` before ``sweep.json`` is
written) builds the batch at the drawn extremes, so a value the scenario refuses as a whole (a
cross-field rule) or a field that cannot vary per run is refused before the first chunk too.
"""

from __future__ import annotations

import math
import tomllib
import typing
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, Field, model_validator

from ..engine import layout
from ..engine.kernels import FIXED_KINDS_MIN_WORK
from .._config import Frozen
from ..dynamics import rotate
from ..batch import Batch
from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict

QUANTILES = (0.1, 0.5, 0.9)


class Distribution(Frozen):
    """``uniform(low, high)``, ``normal(mean, std)``, ``lognormal(mean, std)`` of the log, or
    ``choice(values)``; ``normal`` and ``lognormal`` are truncated to ``[low, high]`` when either
    is given (bounds of the value, not of its log)."""

    dist: Literal["uniform", "normal", "lognormal", "choice"]
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = Field(None, ge=0.0)
    values: list[float] | None = None

    @model_validator(mode="after")
    def _params(self):
        need = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("mean", "std"),
                "choice": ("values",)}[self.dist]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(f"dist = {self.dist!r} needs {', '.join(missing)}")
        for k in ("low", "high", "mean", "std"):
            v = getattr(self, k)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{k} must be finite (got {v!r})")
        if self.values is not None and not all(math.isfinite(v) for v in self.values):
            raise ValueError("choice values must be finite")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise ValueError(f"{self.dist} needs low <= high")
        if self.truncated:
            if self.low is not None and self.high is not None and self.low == self.high:
                raise ValueError(f"a truncated {self.dist} needs low < high")
            if not self.std > 0:
                raise ValueError(f"a truncated {self.dist} needs std > 0")
            if self.dist == "lognormal" and self.high is not None and not self.high > 0:
                raise ValueError("a truncated lognormal needs high > 0 (its values are positive)")
        if self.dist == "choice" and not self.values:
            raise ValueError("choice needs a non-empty list of values")
        return self

    @property
    def truncated(self) -> bool:
        return self.dist in ("normal", "lognormal") and (self.low is not None or self.high is not None)

    def support(self) -> tuple[float, bool, float, bool]:
        """``(lo, lo_open, hi, hi_open)``: every draw ``x`` has ``lo <= x <= hi`` (``<`` at an
        open end)."""
        if self.dist == "choice":
            return min(self.values), False, max(self.values), False
        if self.dist == "uniform":
            return self.low, False, self.high, False  # rounding can give high itself
        lo, lo_open = (-math.inf, True) if self.dist == "normal" else (0.0, True)
        if self.low is not None and (self.dist == "normal" or self.low > 0):
            lo, lo_open = self.low, False
        hi, hi_open = (self.high, False) if self.high is not None else (math.inf, True)
        return lo, lo_open, hi, hi_open

    def describe(self) -> str:
        if self.dist == "choice":
            return f"choice of {[float(v) for v in self.values]}"
        if self.dist == "uniform":
            return f"uniform on [{self.low:g}, {self.high:g}]"
        text = f"{self.dist}(mean {self.mean:g}, std {self.std:g})"
        if self.truncated:
            lo, _, hi, _ = self.support()
            text += f" truncated to [{lo:g}, {hi:g}]"
        return text

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.dist == "uniform":
            return rng.uniform(self.low, self.high, n)
        if self.truncated:
            from scipy.stats import truncnorm

            lo, _, hi, _ = self.support()
            if self.dist == "lognormal":
                lo_t, hi_t = (math.log(lo) if lo > 0 else -math.inf), math.log(hi) if math.isfinite(hi) else math.inf
            else:
                lo_t, hi_t = lo, hi
            a, b = (lo_t - self.mean) / self.std, (hi_t - self.mean) / self.std
            x = truncnorm.rvs(a, b, loc=self.mean, scale=self.std, size=n, random_state=rng)
            return np.clip(np.exp(x) if self.dist == "lognormal" else x, lo, hi)  # exp(log(lo)) may round below lo
        if self.dist == "normal":
            return rng.normal(self.mean, self.std, n)
        if self.dist == "lognormal":
            return rng.lognormal(self.mean, self.std, n)
        return rng.choice(np.asarray(self.values, float), n)


_OPS = ("ge", "gt", "le", "lt")


def _bounds_of(items) -> list[tuple[str, float]]:
    return [(op, float(getattr(m, op))) for m in items for op in _OPS
            if isinstance(getattr(m, op, None), (int, float))]


def _constraints(info) -> list[tuple[str, float]]:
    """The bounds ``(op, value)``, op one of ge/gt/le/lt, of a pydantic field: the constraints
    pydantic keeps in its metadata (``Field(ge=...)``) and in ``Annotated`` arguments."""
    out = _bounds_of(info.metadata)

    def walk(tp):
        if typing.get_origin(tp) is typing.Annotated:
            args = typing.get_args(tp)
            out.extend(_bounds_of(args[1:]))
            walk(args[0])
        else:
            for a in typing.get_args(tp):
                walk(a)

    walk(info.annotation)
    return out


def _is_int(info) -> bool:
    ann = info.annotation
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann is int


def field_range(scenario: Scenario, name: str):
    """``(bounds, integer)`` of the scenario field ``name`` (dotted, as in ``fields``): its
    ``annotated_types`` constraints and whether it holds whole numbers. A name that is not a
    scalar number field of ``scenario`` is a :class:`ConfigError`."""
    parts = name.split(".")
    node, info, path = scenario, None, []
    for i, part in enumerate(parts):
        if isinstance(node, BaseModel):
            fields = type(node).model_fields
            key = next((k for k, f in fields.items() if part in (k, f.alias)), None)
            if key is None:
                where = ".".join(path) or "the scenario"
                raise ConfigError(f"fields.{name}: {where} has no field {part!r} (it has: "
                                  f"{', '.join(f.alias or k for k, f in fields.items())})")
            info, node = fields[key], getattr(node, key)
        elif isinstance(node, (tuple, list)) and part.isdigit() and int(part) < len(node) and i == len(parts) - 1:
            node = node[int(part)]  # a component of a vector field: its own bounds are the field's
        else:
            raise ConfigError(f"fields.{name}: {'.'.join(path)} is not a section or a vector")
        path.append(part)
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise ConfigError(f"fields.{name}: not a number field (it holds {node!r})")
    return _constraints(info), _is_int(info) and isinstance(node, int)


def _range_text(bounds) -> str:
    sym = {"ge": "<=", "gt": "<", "le": "<=", "lt": "<"}
    lo = [f"{v:g} {sym[op]}" for op, v in bounds if op in ("ge", "gt")]
    hi = [f"{sym[op]} {v:g}" for op, v in bounds if op in ("le", "lt")]
    return " ".join(lo + ["value"] + hi)


def check_support(scenario: Scenario, name: str, dist: Distribution) -> None:
    """Refuse (:class:`ConfigError`) a distribution that can draw a value the field does not allow."""
    bounds, integer = field_range(scenario, name)
    if integer and (dist.dist != "choice" or any(v != math.floor(v) for v in dist.values)):
        raise ConfigError(f"fields.{name}: an integer field; use dist = \"choice\" with whole numbers "
                          f"(got {dist.describe()})")
    lo, lo_open, hi, hi_open = dist.support()
    inside = {"ge": lambda v: lo >= v, "gt": lambda v: lo > v or (lo == v and lo_open),
              "le": lambda v: hi <= v, "lt": lambda v: hi < v or (hi == v and hi_open)}
    bad = [op for op, v in bounds if not inside[op](v)]
    if not bad:
        return
    allowed = _range_text(bounds)
    if any(math.isinf(lo if op in ("ge", "gt") else hi) for op in bad):
        raise ConfigError(f"fields.{name}: {dist.describe()} is unbounded, but {name} allows {allowed}; "
                          "truncate it with low/high inside that range (or use uniform or choice)")
    raise ConfigError(f"fields.{name}: {dist.describe()} leaves the range {name} allows ({allowed})")


class MonteCarloSpec(Frozen):
    """A Monte Carlo sweep over a base scenario."""

    scenario_toml: str = Field(default_factory=lambda: Scenario().to_toml())
    runs: int = Field(1000, ge=1, le=100_000_000)
    seed: int = Field(0, ge=0, lt=2**63)
    extent: float | None = Field(10.0, gt=0.0)
    fields: dict[str, Distribution] = {}
    horizon_norm: float = Field(300.0, gt=0.0, allow_inf_nan=False)
    tolerance: float = Field(0.05, gt=0.0, lt=1.0)
    chunk_size: int = Field(4096, ge=1)

    @model_validator(mode="after")
    def _supports(self):
        if self.fields:
            try:
                sc = self.scenario
                for name, dist in sorted(self.fields.items()):
                    check_support(sc, name, dist)
            except ConfigError as exc:
                raise ValueError(str(exc)) from None
        return self

    def check(self) -> None:
        """Refuse (:class:`ConfigError`) a spec whose runs cannot be flown, before the first chunk:
        builds the batch at every field's smallest, largest and median draw, so the scenario's
        own rules and the engine's per-run structure are checked on the values the sweep will use."""
        if not self.fields:
            return
        tab = self.table()
        fields = {k: np.array([v.min(), v.max(), np.median(v)]) for k, v in tab.items() if k not in ("xt0", "yt0")}
        try:
            Batch(self.scenario, np.zeros(3), np.zeros(3), fields=fields)
        except ConfigError as exc:
            lines = str(exc).splitlines() or ["refused"]
            raise ConfigError("\n".join(f"fields (at the drawn extremes): {line}" for line in lines)) from None

    @property
    def scenario(self) -> Scenario:
        base = scenario_from_dict(tomllib.loads(self.scenario_toml))
        return base.replace(**{"run.horizon": self.horizon_norm * base.normalisation().time,
                               "run.tolerance": self.tolerance})

    @property
    def n_chunks(self) -> int:
        return -(-self.runs // self.chunk_size)

    def table(self) -> dict[str, np.ndarray]:
        """Every run's starts and drawn values (deterministic in ``seed``)."""
        rng = np.random.default_rng(self.seed)
        if self.extent is None:
            sc = self.scenario
            pos, head = sc.initial.arrays()
            R = sc.loiter_radius
            c, s = np.cos(head[0]), np.sin(head[0])
            xt, yt = rotate(c, s, pos[0, 0], pos[0, 1])  # paper eq. (3)
            xt, yt = xt / R, yt / R
            starts = {"xt0": np.full(self.runs, xt), "yt0": np.full(self.runs, yt)}
        else:
            starts = {"xt0": rng.uniform(-self.extent, self.extent, self.runs),
                      "yt0": rng.uniform(-self.extent, self.extent, self.runs)}
        return {**starts, **{k: d.draw(rng, self.runs) for k, d in sorted(self.fields.items())}}

    def compute_chunk(self, index: int) -> xr.Dataset:
        ids = np.arange(index * self.chunk_size, min((index + 1) * self.chunk_size, self.runs))
        tab = {k: v[ids] for k, v in self.table().items()}
        fields = {k: v for k, v in tab.items() if k not in ("xt0", "yt0")}
        batch = Batch(self.scenario, tab["xt0"], tab["yt0"], fields=fields, run_ids=ids)
        # a large sweep compiles the kernel for its kinds whatever the chunk's size; a small one leaves
        # it to the policy (loiter._kernels; the numbers are the same either way)
        met, status = batch.run(early_stop=False,
                                fixed_kinds=True if self.runs * batch.pre.n_steps >= FIXED_KINDS_MIN_WORK else None)
        R, T = batch.pre.norm.length, batch.pre.norm.time
        data = {"status": ("run", status),
                "settle_time": ("run", met[:, layout.MET_FIELDS.index("settle_time")] * T, {"units": "s"}),
                "steady_mean_error": ("run", met[:, layout.MET_FIELDS.index("steady_mean_abs_radius_error")] * R,
                                      {"units": "m"}),
                "steady_max_error": ("run", met[:, layout.MET_FIELDS.index("steady_max_abs_radius_error")] * R,
                                     {"units": "m"}),
                "final_err_norm": ("run", met[:, layout.MET_FIELDS.index("final_err_norm")]),
                "dt_used": ("run", met[:, layout.MET_FIELDS.index("dt_used")] * T, {"units": "s"})}
        coords = {"run": ids, **{k: ("run", v) for k, v in tab.items()}}
        return xr.Dataset(data, coords=coords)

    def finalize(self, ds: xr.Dataset) -> xr.Dataset:
        q = np.asarray(QUANTILES)
        conv = ds["status"].values == layout.CONVERGED
        st = np.where(conv, ds["settle_time"].values, np.nan)
        ds = ds.assign_coords(quantile=q)
        ds["converged_fraction"] = conv.mean()
        ds["settle_time_quantiles"] = ("quantile", np.nanquantile(st, q) if conv.any() else np.full(q.size, np.nan),
                                       {"units": "s", "note": "over converged runs"})
        for name in ("steady_mean_error", "steady_max_error"):
            ds[f"{name}_quantiles"] = ("quantile", np.nanquantile(ds[name].values, q), {"units": "m"})
        ds.attrs.update({"scenario_toml": self.scenario_toml, "seed": self.seed,
                         "horizon_norm": self.horizon_norm, "tolerance": self.tolerance})
        return ds
