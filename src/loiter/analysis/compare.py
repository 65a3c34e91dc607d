"""The comparison suite: every guidance law against every observer that can feed it, on the
flight conditions practitioners complain about (docs/theory.md §11.8), on the batch engine.

A suite file (``loiter/suites/compare.toml``) lists scenarios, laws, observers and which observers each
law is paired with; a *cell* is one ``(scenario, law, observer)`` triple, flown from the same
seeded starts — and, with a noisy sensor, the same noise (the runs' ids key every draw) — as every
other cell of its scenario, so differences between cells are differences between methods, not
between draws. :func:`run_compare` flies every cell with :class:`loiter.batch.Batch` (metrics only,
no trajectories) and returns a labelled dataset; :func:`format_markdown` and :func:`to_dataframe`
turn it into the table of ``docs/compare.md``.

Definitions (all in physical units):

* **converged** — from the settle time to the end of the horizon (and for at least one revolution)
  the drone stays within ``tolerance · R`` of the loiter circle, flying it in the loiter direction
  (the engine's band check). ``settle_time`` is that time; ``failed`` the fraction of runs that
  do not converge (including diverged and non-finite runs). The same with ``capture_tolerance``
  gives ``capture_time`` / ``capture_failed``: a coarse "did it reach the circle at all".
* **settle-time quantiles** are over *all* runs, a failed run counting as never: the median is
  ``inf`` ("not reached") when more than half the runs fail, the 90th percentile when more than
  10 % fail. A law that converges in one run of 32 does not look fast.
* **steady radius error** — ``|ρ - R|`` over the last ``run.steady_revolutions`` revolutions of the
  horizon (converged or not). Per run: its mean and its maximum over that window. Per cell:
  ``steady_mean_error`` and ``steady_max_error`` are the medians over the runs of those (the
  typical run: a run that has not arrived yet does not swamp the error of those that orbit), and
  ``steady_worst_error`` the maximum over the runs (the worst run). Diverged and non-finite runs
  are left out (they are counted in ``failed`` and ``diverged``).
* **control effort** — ``u_rms_ratio``: the RMS of the commanded turn rate over the horizon divided
  by the loiter turn rate ``v/R`` (1 = exactly the turn the loiter needs; ``umax/(v/R)`` = saturated
  all the time); ``effort`` is ``∫ u² dt`` [rad²/s] per run.
* **saturated** — the fraction of the horizon with ``|u| ≥ umax``.
* **moving target, wind** — ``target_speed`` / ``wind_speed`` are fractions of the airspeed; the
  direction is drawn per run (``motion_direction``): the target moves towards it, the wind comes
  from it. A steady wind ``w`` is exactly a target moving at ``-w`` (:mod:`loiter.wind`), so a wind
  scenario flies the same relative motion as the target scenario of the same speed and start set.
* **sign changes per minute** of the commanded turn rate, counted at the integration steps (the
  engine undercounts chattering that happens between RK4 stages, see
  :mod:`loiter.guidance.sliding_mode`).

The default suite (``loiter compare``) is ``compare.toml`` shipped with the package
(:func:`default_suite_path`).
"""

from __future__ import annotations

import math
import re
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from pydantic import Field, field_validator, model_validator

from .. import __version__
from ..engine import layout
from .._config import Frozen, Length, build, read_toml
from ..batch import Batch
from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict

__all__ = ["CompareSuite", "SUMMARY_FIELDS", "default_suite_path", "format_markdown", "load_suite",
           "run_compare", "suite_from_dict", "to_dataframe", "write_outputs"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")

#: per-cell summary variables of the dataset, in table order
SUMMARY_FIELDS = ("failed", "settle_time_median", "settle_time_p90", "capture_failed",
                  "capture_time_median", "steady_mean_error", "steady_max_error", "steady_worst_error",
                  "u_rms_ratio", "saturated_fraction", "sign_changes_per_min", "diverged")

_M = {name: i for i, name in enumerate(layout.MET_FIELDS)}


# --- the suite file -------------------------------------------------------------------------------

def _check_name(v: str) -> str:
    if not _NAME.match(v):
        raise ValueError(f"names are letters, digits, '_', '-', '.' (got {v!r})")
    return v


class Mode(Frozen):
    """A run mode: ``starts`` runs per cell (the first ``starts`` of the scenario's draws)."""

    starts: int = Field(ge=1, le=100_000)


class StartSet(Frozen):
    """Starts drawn uniformly in area over the annulus ``range = [lo, hi]`` (loiter radii), with a
    uniform bearing and a uniform heading relative to the line of sight."""

    range: tuple[float, float]

    @field_validator("range")
    @classmethod
    def _ordered(cls, v):
        lo, hi = v
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ValueError(f"expected [lo, hi] with 0 <= lo <= hi, finite (got {list(v)})")
        if hi <= 0.0:
            raise ValueError("hi must be > 0")
        return v


class LawEntry(Frozen):
    """One law of the suite: the guidance ``law`` kind (default: the entry's name), its ``params``
    and the ``observers`` it is paired with (an observer set's name or a list of observers)."""

    law: str | None = None
    params: dict[str, Any] = {}
    observers: str | list[str]

    @field_validator("params")
    @classmethod
    def _no_reserved(cls, v):
        for key in ("law", "radius"):
            if key in v:
                raise ValueError(f"{key!r} is set by the suite (the entry's law / the scenario's radius), "
                                 "not in params")
        return v

    @field_validator("observers")
    @classmethod
    def _non_empty(cls, v):
        if isinstance(v, list) and not v:
            raise ValueError("give at least one observer")
        return v


class ScenarioEntry(Frozen):
    """One flight condition: the ``starts`` set, an optional loiter ``radius``, a target moving at
    ``target_speed`` or a steady wind of ``wind_speed`` (fractions of the airspeed; the direction
    is drawn per run), and scenario ``sections`` merged over the suite's ``[base]``."""

    name: str
    description: str = ""
    starts: str
    radius: Length | None = Field(None, gt=0.0)
    target_speed: float = Field(0.0, ge=0.0, lt=1.0)
    wind_speed: float = Field(0.0, ge=0.0, lt=1.0)
    sections: dict[str, dict[str, Any]] = {}

    @field_validator("name")
    @classmethod
    def _valid_name(cls, v):
        return _check_name(v)

    @field_validator("sections")
    @classmethod
    def _known_sections(cls, v):
        allowed = set(Scenario.model_fields) - {"name", "description", "guidance", "observer", "initial"}
        for key in v:
            if key not in allowed:
                raise ValueError(f"section {key!r} cannot be set here; allowed: {', '.join(sorted(allowed))} "
                                 "(guidance and observer come from [laws] and [observers], the starts "
                                 "from [starts])")
        return v


class CompareSuite(Frozen):
    """A comparison suite (see ``loiter/suites/compare.toml`` for the annotated default)."""

    name: str = "compare"
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63)
    tolerance: float = Field(0.05, gt=0.0, lt=1.0)
    capture_tolerance: float = Field(0.2, gt=0.0, lt=1.0)
    radius: Length = Field(gt=0.0)
    modes: dict[str, Mode]
    base: dict[str, dict[str, Any]] = {}
    starts: dict[str, StartSet]
    observers: dict[str, dict[str, Any]]
    observer_sets: dict[str, list[str]] = {}
    laws: dict[str, LawEntry]
    scenarios: list[ScenarioEntry]

    @field_validator("modes")
    @classmethod
    def _both_modes(cls, v):
        missing = [m for m in ("full", "quick") if m not in v]
        if missing:
            raise ValueError(f"needs [modes.full] and [modes.quick] (missing: {', '.join(missing)})")
        return v

    @field_validator("laws", "observers", "starts", "observer_sets")
    @classmethod
    def _names(cls, v):
        for key in v:
            _check_name(key)
        return v

    @field_validator("laws", "scenarios", "observers")
    @classmethod
    def _non_empty(cls, v):
        if not v:
            raise ValueError("must not be empty")
        return v

    @field_validator("base")
    @classmethod
    def _base_sections(cls, v):
        for key in ("guidance", "observer", "initial"):
            if key in v:
                raise ValueError(f"[base.{key}] is not allowed: guidance comes from [laws], the observer "
                                 "from [observers], the starts from [starts]")
        return v

    @model_validator(mode="after")
    def _suite_owned_fields(self):
        for where, sections in [("base", self.base)] + [(f"scenarios.{i}.sections", s.sections)
                                                        for i, s in enumerate(self.scenarios)]:
            for key in ("tolerance", "seed"):
                if key in sections.get("run", {}):
                    raise ValueError(f"{where}.run.{key}: set by the suite's top-level {key}")
        return self

    @model_validator(mode="after")
    def _unique_scenarios(self):
        seen = set()
        for s in self.scenarios:
            if s.name in seen:
                raise ValueError(f"scenario name {s.name!r} is used twice")
            seen.add(s.name)
        return self

    # --- derived ------------------------------------------------------------------------------
    def law_observers(self, law: str) -> list[str]:
        """The observers the law ``law`` is paired with (its set resolved)."""
        obs = self.laws[law].observers
        return list(self.observer_sets[obs]) if isinstance(obs, str) else list(obs)

    def pairs(self) -> list[tuple[str, str]]:
        """Every ``(law, observer)`` pair, in the file's order."""
        return [(law, ob) for law in self.laws for ob in self.law_observers(law)]


def _deep_merge(a: dict, b: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in a.items()}
    for k, v in b.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _reprefix(exc: ConfigError, section: str, prefix: str) -> ConfigError:
    """``exc`` with ``section.`` at the start of each line replaced by ``prefix``."""
    lines = []
    for line in str(exc).splitlines():
        if line.startswith(section + ".") or line.startswith(section + ":"):
            line = prefix + line[len(section):]
        lines.append(line)
    return ConfigError("\n".join(lines))


class _Cell:
    __slots__ = ("scenario", "law", "observer", "sc", "index")

    def __init__(self, scenario: str, law: str, observer: str, sc: Scenario, index: int):
        self.scenario, self.law, self.observer, self.sc, self.index = scenario, law, observer, sc, index


def _validate(suite: CompareSuite) -> list[_Cell]:
    """Cross-check the suite's references and build every cell's scenario (errors name the field)."""
    for name, members in suite.observer_sets.items():
        for j, ob in enumerate(members):
            if ob not in suite.observers:
                raise ConfigError(f"observer_sets.{name}.{j}: unknown observer {ob!r}; known: "
                                  f"{', '.join(suite.observers)}")
    for law, entry in suite.laws.items():
        obs = entry.observers
        if isinstance(obs, str):
            if obs not in suite.observer_sets:
                raise ConfigError(f"laws.{law}.observers: {obs!r} is not an observer set; known sets: "
                                  f"{', '.join(suite.observer_sets) or '(none)'}")
        else:
            for j, ob in enumerate(obs):
                if ob not in suite.observers:
                    raise ConfigError(f"laws.{law}.observers.{j}: unknown observer {ob!r}; known: "
                                      f"{', '.join(suite.observers)}")
    for i, s in enumerate(suite.scenarios):
        if s.starts not in suite.starts:
            raise ConfigError(f"scenarios.{i}.starts: unknown start set {s.starts!r}; known: "
                              f"{', '.join(suite.starts)}")
        if s.target_speed > 0 and "target" in s.sections:
            raise ConfigError(f"scenarios.{i}.target_speed: give either target_speed or a [target] section")
        if s.wind_speed > 0 and "velocity" in s.sections.get("wind", {}):
            raise ConfigError(f"scenarios.{i}.wind_speed: give either wind_speed or wind.velocity")

    try:
        base = scenario_from_dict(suite.base)
    except ConfigError as exc:
        raise ConfigError(f"base: {exc}") from None
    # each observer and each law alone on the base scenario (their own parameter errors)
    for name, section in suite.observers.items():
        try:
            base.replace(observer=section)
        except ConfigError as exc:
            raise _reprefix(exc, "observer", f"observers.{name}") from None
    for name, entry in suite.laws.items():
        try:
            base.replace(guidance={"law": entry.law or name, **entry.params, "radius": suite.radius})
        except ConfigError as exc:
            msg = str(exc)
            if msg.startswith("guidance.radius ("):
                raise ConfigError(f"radius: {msg.split(' ', 1)[1]}") from None
            if msg.startswith("guidance: Input tag"):
                raise ConfigError(f"laws.{name}.law: unknown guidance law {entry.law or name!r} "
                                  f"({msg.split(': ', 1)[1]})") from None
            raise _reprefix(exc, "guidance", f"laws.{name}.params") from None

    cells = []
    for i, s in enumerate(suite.scenarios):
        data = _deep_merge(suite.base, s.sections)
        data.setdefault("run", {})["tolerance"] = suite.tolerance
        data["run"]["seed"] = suite.seed
        data["name"] = s.name
        data["description"] = s.description
        try:
            sc0 = scenario_from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"scenarios.{i} ({s.name}): {exc}") from None
        v = sc0.vehicle.speed
        if s.target_speed > 0:
            data["target"] = {"kind": "constant_velocity", "velocity": [s.target_speed * v, 0.0]}
        if s.wind_speed > 0:
            data["wind"] = {**data.get("wind", {}), "velocity": [s.wind_speed * v, 0.0]}
        radius = suite.radius if s.radius is None else s.radius
        for law, ob in suite.pairs():
            entry = suite.laws[law]
            cell = dict(data, guidance={"law": entry.law or law, **entry.params, "radius": radius},
                        observer=suite.observers[ob])
            try:
                sc = scenario_from_dict(cell)
            except ConfigError as exc:
                raise ConfigError(f"scenarios.{i} ({s.name}) with laws.{law} and observers.{ob}: {exc}") from None
            cells.append(_Cell(s.name, law, ob, sc, i))
    return cells


def default_suite_path() -> Path:
    """The suite file ``loiter compare`` reads by default: ``compare.toml`` shipped with the package
    (:func:`loiter.shipped.suite_path`; in a source tree ``src/loiter/suites/compare.toml``).
    Raises :class:`ConfigError` naming the place when it is missing."""
    from ..shipped import folder

    path = folder("suites") / "compare.toml"
    if not path.is_file():
        raise ConfigError(f"suite: no default suite file: looked for {path} (shipped with the package); "
                          "give the suite file: loiter compare SUITE.toml")
    return path


def load_suite(path: str | Path | None = None) -> CompareSuite:
    """Read and validate a suite file (default :func:`default_suite_path`); errors name the field."""
    path = default_suite_path() if path is None else Path(path)
    return _load(path)[0]


def suite_from_dict(data: dict) -> CompareSuite:
    """Validate a dict (as read from TOML) into a :class:`CompareSuite`, checking every reference
    and building every cell's scenario; errors name the field."""
    return _build(data)[0]


def _build(data: dict) -> tuple[CompareSuite, list[_Cell]]:
    if not isinstance(data, dict):
        raise ConfigError("suite: expected a table")
    suite = build(CompareSuite, data)
    return suite, _validate(suite)


def _load(path: Path) -> tuple[CompareSuite, list[_Cell], str]:
    data, text = read_toml(path, "suite file")
    return (*_build(data), text)


# --- running --------------------------------------------------------------------------------------

def _draws(suite: CompareSuite, scenario: ScenarioEntry, n: int) -> np.ndarray:
    """``(n, 3)`` uniform draws of a scenario's starts: the first rows do not depend on ``n`` (the
    quick mode flies the first starts of the full mode), and the stream is keyed by the name of the
    start set, so scenarios with the same set fly the same starts (in loiter radii) and the same
    directions of target motion / wind — they differ only in the flight condition — and adding or
    reordering scenarios changes nobody's starts."""
    rng = np.random.default_rng([suite.seed, zlib.crc32(scenario.starts.encode())])
    return rng.random((n, 3))


def _starts(suite: CompareSuite, scenario: ScenarioEntry, n: int):
    u = _draws(suite, scenario, n)
    lo, hi = suite.starts[scenario.starts].range
    r = np.sqrt(lo * lo + u[:, 0] * (hi * hi - lo * lo))
    bearing = 2.0 * np.pi * u[:, 1]
    direction = 2.0 * np.pi * u[:, 2]  # of the target's motion / where the wind comes from
    return r * np.cos(bearing), r * np.sin(bearing), direction


def _quantile_inf(values: np.ndarray, q: float) -> float:
    """Linear-interpolation quantile of values that may be ``inf`` (``inf`` if it touches one)."""
    s = np.sort(values)
    if s.size == 0:
        return math.nan
    pos = q * (s.size - 1)
    lo, hi = int(math.floor(pos)), int(math.ceil(pos))
    if not (math.isfinite(s[lo]) and math.isfinite(s[hi])):
        return math.inf
    return float(s[lo] + (pos - lo) * (s[hi] - s[lo]))


def _run_cell(cell: _Cell, suite: CompareSuite, entry: ScenarioEntry, n: int) -> dict[str, np.ndarray]:
    xt0, yt0, direction = _starts(suite, entry, n)
    sc = cell.sc
    fields = {}
    v = sc.vehicle.speed
    if entry.target_speed > 0:
        fields["target.velocity.0"] = entry.target_speed * v * np.cos(direction)
        fields["target.velocity.1"] = entry.target_speed * v * np.sin(direction)
    if entry.wind_speed > 0:
        # the wind blows *towards* direction + π: over the ground the drone then moves relative to
        # the target exactly as with a target moving towards ``direction`` at the same speed
        fields["wind.velocity.0"] = -entry.wind_speed * v * np.cos(direction)
        fields["wind.velocity.1"] = -entry.wind_speed * v * np.sin(direction)
    batch = Batch(sc, xt0, yt0, fields=fields, run_ids=np.arange(n))
    met, status = batch.run(early_stop=False, tol=suite.tolerance)
    met_c, status_c = batch.run(early_stop=False, tol=suite.capture_tolerance)
    norm = batch.pre.norm
    R, T = norm.length, norm.time
    t_end = met[:, _M["t_end"]]
    umax = float(batch.pre.veh[0, 0])
    return {
        "status": status.astype(np.int8),
        "settle_time": met[:, _M["settle_time"]] * T,
        "capture_status": status_c.astype(np.int8),
        "capture_time": met_c[:, _M["settle_time"]] * T,
        "steady_mean_error": met[:, _M["steady_mean_abs_radius_error"]] * R,
        "steady_max_error": met[:, _M["steady_max_abs_radius_error"]] * R,
        "final_radius_error": met[:, _M["final_radius_error"]] * R,
        "u_rms_ratio": np.sqrt(met[:, _M["effort"]] / t_end),
        "effort": met[:, _M["effort"]] * v / R,  # ∫u² dt: (v/R)² per normalised u², T per time unit
        "saturated_fraction": met[:, _M["saturated_time"]] / t_end,
        "sign_changes_per_min": met[:, _M["sign_changes"]] / (t_end * T / 60.0),
        "start_x": xt0 * R,
        "start_y": yt0 * R,
        "motion_direction": np.degrees(direction) if fields else np.full(n, np.nan),
        "_umax_ratio": np.full(n, umax),
    }


_RUN_ATTRS = {
    "status": {"long_name": f"run status at the tolerance ({', '.join(f'{k}: {v}' for k, v in layout.STATUS.items())})"},
    "settle_time": {"units": "s", "long_name": "time from which the run stays within tolerance (NaN: never)"},
    "capture_status": {"long_name": "run status at the capture tolerance"},
    "capture_time": {"units": "s", "long_name": "time from which the run stays within the capture tolerance"},
    "steady_mean_error": {"units": "m", "long_name": "mean |rho - R| over the last revolutions"},
    "steady_max_error": {"units": "m", "long_name": "max |rho - R| over the last revolutions"},
    "final_radius_error": {"units": "m", "long_name": "rho - R at the end of the horizon"},
    "u_rms_ratio": {"units": "1", "long_name": "RMS commanded turn rate / loiter turn rate v/R"},
    "effort": {"units": "rad2 s-1", "long_name": "integral of u^2 over the horizon"},
    "saturated_fraction": {"units": "1", "long_name": "fraction of the horizon with |u| >= umax"},
    "sign_changes_per_min": {"units": "min-1", "long_name": "sign changes of u per minute (at the steps)"},
    "start_x": {"units": "m", "long_name": "start position relative to the target, x (initial heading +x)"},
    "start_y": {"units": "m", "long_name": "start position relative to the target, y"},
    "motion_direction": {"units": "deg", "long_name": "direction of the target's motion, or the direction the "
                                                      "wind comes from (NaN: neither)"},
}

_SUMMARY_ATTRS = {
    "failed": {"units": "1", "long_name": "fraction of runs not converged at the tolerance"},
    "settle_time_median": {"units": "s", "long_name": "median settle time over all runs (inf: not reached)"},
    "settle_time_p90": {"units": "s", "long_name": "90th percentile of the settle time over all runs (inf: not reached)"},
    "capture_failed": {"units": "1", "long_name": "fraction of runs not converged at the capture tolerance"},
    "capture_time_median": {"units": "s", "long_name": "median capture time over all runs (inf: not reached)"},
    "steady_mean_error": {"units": "m", "long_name": "median over runs of the mean |rho - R| over the last revolutions"},
    "steady_max_error": {"units": "m", "long_name": "median over runs of the max |rho - R| over the last revolutions"},
    "steady_worst_error": {"units": "m", "long_name": "max over runs and the last revolutions of |rho - R|"},
    "u_rms_ratio": {"units": "1", "long_name": "mean over runs of RMS u / (v/R)"},
    "saturated_fraction": {"units": "1", "long_name": "mean over runs of the saturated fraction of the horizon"},
    "sign_changes_per_min": {"units": "min-1", "long_name": "mean over runs of sign changes of u per minute"},
    "diverged": {"units": "1", "long_name": "fraction of runs diverged or non-finite"},
}


def _summary(runs: dict[str, np.ndarray]) -> dict[str, float]:
    st = runs["status"]
    ok = st == layout.CONVERGED
    finished = (st == layout.CONVERGED) | (st == layout.NOT_CONVERGED)
    settle = np.where(ok, runs["settle_time"], np.inf)
    capture = np.where(runs["capture_status"] == layout.CONVERGED, runs["capture_time"], np.inf)

    def over(name, fn):
        vals = runs[name][finished]
        vals = vals[np.isfinite(vals)]
        return float(fn(vals)) if vals.size else math.nan

    return {
        "failed": float(1.0 - ok.mean()),
        "settle_time_median": _quantile_inf(settle, 0.5),
        "settle_time_p90": _quantile_inf(settle, 0.9),
        "capture_failed": float(1.0 - (runs["capture_status"] == layout.CONVERGED).mean()),
        "capture_time_median": _quantile_inf(capture, 0.5),
        "steady_mean_error": over("steady_mean_error", np.median),
        "steady_max_error": over("steady_max_error", np.median),
        "steady_worst_error": over("steady_max_error", np.max),
        "u_rms_ratio": over("u_rms_ratio", np.mean),
        "saturated_fraction": over("saturated_fraction", np.mean),
        "sign_changes_per_min": over("sign_changes_per_min", np.mean),
        "diverged": float(np.mean(~finished)),
    }


def run_compare(suite_path: str | Path | None = None, *, quick: bool = False,
                progress: bool = False) -> xr.Dataset:
    """Fly every cell of the suite and return the per-run results and the per-cell summary.

    Parameters
    ----------
    suite_path : path, optional
        The suite file (default :func:`default_suite_path`).
    quick : bool
        Fly ``[modes.quick]`` (a few starts per cell, for smoke tests) instead of ``[modes.full]``.
    progress : bool
        Show a progress bar over the cells (on stderr).

    Returns
    -------
    xarray.Dataset
        Dimensions ``cell`` (one ``(scenario, law, observer)`` triple each, with those as
        coordinates plus ``information``, ``loiter_radius`` and ``horizon``) and ``run``. Per-run
        variables ``(cell, run)``: ``status``, ``settle_time``, ``capture_status``,
        ``capture_time``, ``steady_mean_error``, ``steady_max_error``, ``final_radius_error``,
        ``u_rms_ratio``, ``effort``, ``saturated_fraction``, ``sign_changes_per_min``, the start
        ``start_x``/``start_y`` and ``motion_direction``. Per-cell summaries
        (:data:`SUMMARY_FIELDS`) are named ``summary_<field>``. The suite's TOML text, the mode, the
        tolerances, the package version and the wall time are in the attributes.
    """
    t0 = time.perf_counter()
    path = default_suite_path() if suite_path is None else Path(suite_path)
    suite, cells, text = _load(path)
    mode = "quick" if quick else "full"
    n = suite.modes[mode].starts
    entries = {s.name: s for s in suite.scenarios}

    it = cells
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(cells, desc="compare", unit="cell", leave=False)
        it = bar
    per_run: dict[str, list] = {}
    summary: dict[str, list] = {f: [] for f in SUMMARY_FIELDS}
    for cell in it:
        if bar is not None:
            bar.set_postfix_str(f"{cell.scenario} {cell.law}/{cell.observer}")
        runs = _run_cell(cell, suite, entries[cell.scenario], n)
        for k, v in runs.items():
            per_run.setdefault(k, []).append(v)
        for k, v in _summary(runs).items():
            summary[k].append(v)
    if bar is not None:
        bar.close()

    umax = np.array([v[0] for v in per_run.pop("_umax_ratio")])
    data = {k: (("cell", "run"), np.stack(v), _RUN_ATTRS[k]) for k, v in per_run.items()}
    data.update({f"summary_{k}": ("cell", np.asarray(v, float), _SUMMARY_ATTRS[k]) for k, v in summary.items()})
    coords = {
        "cell": np.arange(len(cells)),
        "run": np.arange(n),
        "scenario": ("cell", [c.scenario for c in cells]),
        "law": ("cell", [c.law for c in cells]),
        "observer": ("cell", [c.observer for c in cells]),
        "information": ("cell", ["full-state" if c.sc.observer.kind == "state_feedback" else "range-only"
                                 for c in cells]),
        "loiter_radius": ("cell", [c.sc.loiter_radius for c in cells], {"units": "m"}),
        "umax_ratio": ("cell", umax, {"units": "1", "long_name": "turn limit / loiter turn rate"}),
        "horizon": ("cell", [c.sc.run.horizon for c in cells], {"units": "s"}),
    }
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({
        "title": f"loiter compare: suite {suite.name!r} ({mode} mode)",
        "suite_name": suite.name,
        "suite_description": suite.description,
        "suite_path": str(path),
        "suite_toml": text,
        "mode": mode,
        "starts_per_cell": n,
        "tolerance": suite.tolerance,
        "capture_tolerance": suite.capture_tolerance,
        "seed": suite.seed,
        "scenario_descriptions": "\n".join(f"{s.name}: {s.description}" for s in suite.scenarios),
        "loiter_version": __version__,
        "runtime_s": time.perf_counter() - t0,
    })
    return ds


# --- tables ---------------------------------------------------------------------------------------

def _columns(ds: xr.Dataset) -> list[tuple[str, str]]:
    """``(summary field, column title)`` in table order (titles carry the tolerances)."""
    tol = f"{ds.attrs['tolerance'] * 100:g}%"
    cap = f"{ds.attrs['capture_tolerance'] * 100:g}%"
    return [("failed", f"fail {tol}"), ("settle_time_median", f"t50 {tol} [s]"),
            ("settle_time_p90", f"t90 {tol} [s]"), ("capture_failed", f"fail {cap}"),
            ("capture_time_median", f"t50 {cap} [s]"), ("steady_mean_error", "mean err [m]"),
            ("steady_max_error", "max err [m]"), ("steady_worst_error", "worst err [m]"),
            ("u_rms_ratio", "u_rms/(v/R)"),
            ("saturated_fraction", "saturated"), ("sign_changes_per_min", "sign ch./min")]


#: the leading columns of every table
KEY_COLUMNS = ("law", "observer")


def to_dataframe(ds: xr.Dataset):
    """The summary as a :class:`pandas.DataFrame`, one row per cell (the CSV's content)."""
    import pandas as pd

    cols = {"scenario": ds["scenario"].values, "law": ds["law"].values, "observer": ds["observer"].values,
            "information": ds["information"].values, "loiter_radius_m": ds["loiter_radius"].values,
            "runs": np.full(ds.sizes["cell"], ds.sizes["run"])}
    units = {"settle_time_median": "_s", "settle_time_p90": "_s", "capture_time_median": "_s",
             "steady_mean_error": "_m", "steady_max_error": "_m", "steady_worst_error": "_m"}
    for f in SUMMARY_FIELDS:
        cols[f + units.get(f, "")] = ds[f"summary_{f}"].values
    return pd.DataFrame(cols)


def _fmt(field: str, x: float) -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "—"
    if field.endswith("_median") or field.endswith("_p90"):
        return f"{x:.0f}"
    if field in ("steady_mean_error", "steady_max_error", "steady_worst_error"):
        return f"{x:.2f}" if x < 10 else (f"{x:.1f}" if x < 100 else f"{x:.0f}")
    if field == "sign_changes_per_min":
        return f"{x:.1f}" if x < 100 else f"{x:.0f}"
    return f"{x:.2f}"


def format_markdown(ds: xr.Dataset) -> str:
    """The summary as Markdown: one table per scenario, rows ``law / observer`` (see the module doc
    for the definitions; ``—`` is "not reached", ``n/a`` "no run to average")."""
    cols = _columns(ds)
    descriptions = dict(line.split(": ", 1) for line in ds.attrs.get("scenario_descriptions", "").splitlines()
                        if ": " in line)
    lines = [f"Suite `{ds.attrs['suite_name']}`, {ds.attrs['mode']} mode: {ds.sizes['run']} starts per cell, "
             f"tolerance {ds.attrs['tolerance'] * 100:g} % of R (capture {ds.attrs['capture_tolerance'] * 100:g} %), "
             f"loiter {ds.attrs['loiter_version']}.", "",
             "fail: fraction of runs that do not stay within the tolerance until the end of the horizon; "
             "t50/t90: median/90th percentile of the time from which they do, over all runs (— : not "
             "reached); mean/max err: |rho - R| over the last revolutions, mean and max, median over "
             "the runs; worst err: the worst run's max; u_rms/(v/R): RMS turn command over the loiter "
             "rate; saturated: fraction of the time at the turn limit; sign ch./min: sign changes of "
             "the turn command per minute; (†x): a fraction x of the runs diverged or became non-finite "
             "(included in fail, left out of the other columns).", ""]
    header = "| " + " | ".join(list(KEY_COLUMNS) + [t for _, t in cols]) + " |"
    rule = "|" + "|".join([":---"] * len(KEY_COLUMNS) + ["---:"] * len(cols)) + "|"
    scen = ds["scenario"].values
    for name in dict.fromkeys(scen):
        idx = np.flatnonzero(scen == name)
        R = float(ds["loiter_radius"].values[idx[0]])
        H = float(ds["horizon"].values[idx[0]])
        desc = descriptions.get(name, "")
        lines += [f"### {name}", "", f"{desc} R = {R:g} m, horizon {H:g} s.".strip(), "", header, rule]
        for i in idx:
            obs = str(ds["observer"].values[i])
            row = [str(ds["law"].values[i]), obs if obs != "truth" else "truth (full state)"]
            row += [_fmt(f, float(ds[f"summary_{f}"].values[i])) for f, _ in cols]
            if float(ds["summary_diverged"].values[i]) > 0:
                row[len(KEY_COLUMNS)] += f" (†{float(ds['summary_diverged'].values[i]):.2f})"
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return "\n".join(lines)


def write_outputs(ds: xr.Dataset, out_dir: str | Path) -> list[Path]:
    """Write ``compare.nc``, ``compare.csv`` and ``compare.md`` to ``out_dir`` (each atomically)."""
    from .._io import atomic_write
    from ..results import write_netcdf

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_netcdf(ds, out / "compare.nc")]
    csv = out / "compare.csv"
    table = to_dataframe(ds)
    atomic_write(csv, lambda tmp: table.to_csv(tmp, index=False, float_format="%.6g"))
    md = atomic_write(out / "compare.md", format_markdown(ds))
    return paths + [csv, md]
