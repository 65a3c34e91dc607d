"""The 6-DOF comparison's suite and its cells (part of :mod:`loiter.aircraft.compare`).

A suite of ``loiter compare``'s schema (:mod:`loiter.analysis.compare_suite`) with ``[base.vehicle]
model = "jsbsim"``; every cell is one ``(scenario, law, observer)`` triple with the suite's seeded
starts, flown on the aircraft and on its Dubins twin (:func:`dubins_twin`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..scenario import Scenario, scenario_from_dict

#: the two models every cell is flown on, in the dataset's ``model`` order
MODELS = ("dubins", "jsbsim")


def default_suite_path() -> Path:
    """The shipped 6-DOF suite, ``suites/compare-6dof.toml``."""
    from ..shipped import suite_path

    return suite_path("compare-6dof")



def _merge(a: dict, b: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in a.items()}
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def dubins_twin(sc: Scenario) -> Scenario:
    """The same scenario on the Dubins model: no airframe, no turbulence (which that model lacks)."""
    data = sc.to_dict()
    data["vehicle"] = {k: v for k, v in data["vehicle"].items() if k not in ("model", "aircraft", "altitude")}
    data["wind"] = {k: v for k, v in data["wind"].items() if k not in ("turbulence", "turbulence_model")}
    return scenario_from_dict(data)


def _starts(seed: int, name: str, lo: float, hi: float, n: int, radius: float):
    """``n`` starts [m] uniform in area over the annulus ``[lo, hi]`` R, bearing uniform, from a stream
    keyed by the suite's seed and the start set's name (the first starts do not depend on ``n``)."""
    import zlib

    u = np.random.default_rng([seed, zlib.crc32(name.encode())]).random((n, 2))
    r = radius * np.sqrt(lo * lo + u[:, 0] * (hi * hi - lo * lo))
    b = 2.0 * np.pi * u[:, 1]
    return [[float(x), float(y)] for x, y in zip(r * np.cos(b), r * np.sin(b))]


def _cells(path: Path, n: int) -> tuple[list[dict], object]:
    """Read the suite and build every cell's scenario (errors name the field)."""
    from ..analysis.compare import load_suite

    suite = load_suite(path)
    model = suite.base.get("vehicle", {}).get("model", "dubins")
    if model != "jsbsim":
        raise ConfigError(f"base.vehicle.model: the 6-DOF comparison needs a suite with [base.vehicle] model = "
                          f"'jsbsim' (got {model!r}); the shipped one is {default_suite_path()}")
    cells = []
    for i, s in enumerate(suite.scenarios):
        for key in ("target_speed", "wind_speed"):
            if getattr(s, key) > 0:
                raise ConfigError(f"scenarios.{i}.{key}: the 6-DOF comparison flies one wind and one target per "
                                  "scenario; give them as sections (wind.velocity, [target])")
        data = _merge(suite.base, s.sections)
        data.setdefault("run", {})["tolerance"] = suite.tolerance
        data["run"]["seed"] = suite.seed
        radius = suite.radius if s.radius is None else s.radius
        lo, hi = suite.starts[s.starts].range
        data["initial"] = {"position": _starts(suite.seed, s.starts, lo, hi, n, radius), "heading": [0.0] * n}
        for law, ob in suite.pairs():
            entry = suite.laws[law]
            cell = dict(data, name=f"{s.name}-{law}-{ob}", description=s.description,
                        guidance={"law": entry.law or law, **entry.params, "radius": radius},
                        observer=suite.observers[ob])
            try:
                sc = scenario_from_dict(cell)
            except ConfigError as exc:
                raise ConfigError(f"scenarios.{i} ({s.name}) with laws.{law} and observers.{ob}: {exc}") from None
            cells.append({"scenario": s.name, "law": law, "observer": ob, "sc": sc})
    return cells, suite
