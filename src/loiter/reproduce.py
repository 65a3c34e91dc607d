"""Reproduce the paper and this project's extended results from one call (``loiter reproduce``).

:func:`reproduce` runs a fixed list of *steps* into one folder ``OUT`` and writes

* ``OUT/manifest.json`` -- for every step: its status (``ok``, ``skipped`` with the reason, or
  ``failed`` with the error), the exact equivalent command (a ``loiter`` sub-command where one
  exists, else the ``python -c`` call of the library), the parameters and seeds, the wall time, the
  files written and the key numbers; the versions of the packages; the total wall time;
* ``OUT/report.html`` -- a self-contained page built *only* from the manifest and the files it
  lists (see :mod:`loiter.report`): every number the page quotes is read from the manifest.

The steps are those of the products (:data:`loiter.products.PRODUCTS`), in order:

=================  ===========================================================================
``figure1``        the time-optimal synthesis (paper Figure 1) and the check of its closed form
                   against a Dubins minimisation (``loiter synthesis``)
``hjb``            the HJB check of the synthesis: observed order of the semi-Lagrangian
                   solution (:func:`loiter.synthesis.min_time_hjb`)
``figure2..4``     the paper's three flights (``loiter simulate paper-fig*``, shipped scenarios)
``animation``      a GIF of the Figure 4 flight (``loiter animate``)
``basin``          basin fraction against α (Theorem 1; ``loiter basin``)
``linearize``      eigenvalues at the target point: the centre manifold (``loiter linearize``)
``disturbance``    steady radius error against target and wind speed (``loiter disturbance``)
``laws``           the law x observer x noise table (:mod:`loiter.analysis.laws`)
``compare``        the comparison with the baselines (:mod:`loiter.analysis.compare`)
=================  ===========================================================================

Each step calls its product's function -- the one its ``loiter`` sub-command calls -- and records
the typed result's key numbers. A step whose library module is not installed is recorded as
``skipped: module not available``; it never fakes numbers. A failing step is recorded
with its error and the others still run. ``quick=True`` uses small grids (see :class:`Settings`);
the measured times of both modes are in ``docs/reproduce.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shlex
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ._io import atomic_write
from ._version import version
from .errors import ConfigError
from .products import Context, Step, StepSkipped, steps
from .products._base import clean as _clean
from .products.flights import FLIGHTS

__all__ = ["FLIGHTS", "STEPS", "STEP_NAMES", "Settings", "Step", "StepSkipped", "find_scenarios_dir", "load_manifest",
           "package_versions", "reproduce", "sizes_summary", "step_sizes", "write_manifest"]

MANIFEST = "manifest.json"
MANIFEST_VERSION = 1
#: Packages whose versions the manifest records.
PACKAGES = ("loiter", "numpy", "scipy", "numba", "xarray", "matplotlib", "dask", "netCDF4", "pydantic",
            "click", "pillow")

#: every step, in order (from :data:`loiter.products.PRODUCTS`, read again by each call of :func:`reproduce`)
STEPS = steps()
STEP_NAMES = tuple(s.name for s in STEPS)


def _by_name() -> dict:
    return {s.name: s for s in steps()}


@dataclass(frozen=True)
class Settings:
    """The sizes of every step. :meth:`for_mode` gives the quick and the full sets."""

    quick: bool = False
    synthesis_n: int = 401
    dubins_points: int = 2000
    hjb_ns: tuple[int, ...] = (5, 10, 20, 40, 80)
    basin_n: int = 41
    basin_alphas: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
    basin_extent: float = 10.0
    basin_horizon: float = 300.0
    basin_tolerance: float = 0.15
    linearize_alphas: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
    disturbance_points: int = 7
    disturbance_max_fraction: float = 0.3
    animation_frames: int = 120
    animation_fps: int = 15
    laws_kwargs: dict = field(default_factory=lambda: {"quick": False, "seed": 0})
    compare_kwargs: dict = field(default_factory=lambda: {"quick": False})

    @classmethod
    def for_mode(cls, quick: bool, **overrides) -> Settings:
        """The full set, or the quick one (small grids, few frames, the quick law/compare tables)."""
        if quick:
            base = cls(quick=True, synthesis_n=201, dubins_points=300, hjb_ns=(5, 10, 20), basin_n=11,
                       basin_alphas=(0.1, 1.0, 3.0, 30.0), disturbance_points=4, animation_frames=20,
                       laws_kwargs={"quick": True, "seed": 0}, compare_kwargs={"quick": True})
        else:
            base = cls()
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ConfigError(f"unknown reproduce settings: {', '.join(sorted(unknown))}")
        return dataclasses.replace(base, **overrides)


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`PACKAGES` (``None`` when a package is missing)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    out = {}
    for name in PACKAGES:
        try:
            out[name] = dist_version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def find_scenarios_dir(path: str | Path | None = None) -> Path:
    """The folder holding the paper's scenario files.

    ``path`` if given; else ``$LOITER_SCENARIOS``; else the scenarios shipped with the package
    (:func:`loiter.shipped.scenarios_dir`).
    """
    from .shipped import scenarios_dir

    cands = [Path(path)] if path else []
    if os.environ.get("LOITER_SCENARIOS"):
        cands.append(Path(os.environ["LOITER_SCENARIOS"]))
    cands.append(scenarios_dir())
    for c in cands:
        if all((c / f).is_file() for _, f, _ in FLIGHTS):
            return c
        if path:  # an explicit folder must hold the files
            break
    raise ConfigError(f"scenarios: no folder with {', '.join(f for _, f, _ in FLIGHTS)} found "
                      f"(looked in {', '.join(map(str, cands))}); pass --scenarios DIR")


def step_sizes(name: str, settings: Settings) -> dict | None:
    """Which sizes produced step ``name``'s numbers, and how they relate to the full run's (the one
    the README quotes): ``{"used", "full", "same_as_full"}``; ``None`` for a step without sizes (the
    paper's three flights are the same in both modes)."""
    step = _by_name().get(name)
    f = step.sizes if step is not None else None
    if f is None:
        return None
    used, full = f(settings), f(Settings.for_mode(False))
    return {"used": used, "full": full, "same_as_full": used == full}


def sizes_summary(settings: Settings) -> dict:
    """The manifest's statement of the run's sizes: which steps ran at other sizes than the full
    run (whose numbers the README quotes)."""
    smaller = [n for n, s in _by_name().items() if s.sizes and not step_sizes(n, settings)["same_as_full"]]
    return {"mode": "quick" if settings.quick else "full", "readme_quotes": "full",
            "steps_not_at_full_size": smaller}


def _echo(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def reproduce(out_dir: str | Path = "loiter-out", *, quick: bool = False, only=None, skip=(),
              scenarios_dir: str | Path | None = None, report: bool = True,
              progress: bool | Callable[[str], None] = True, settings: Settings | None = None) -> dict:
    """Run the steps into ``out_dir``, write ``manifest.json`` (and ``report.html``); return the manifest.

    Parameters
    ----------
    out_dir : path
        Output folder (created). Rerunning into the same folder overwrites the files and resumes
        the basin sweep when its settings are unchanged.
    quick : bool
        Small grids (:meth:`Settings.for_mode`); measured under 2 minutes on 2 cores.
    only, skip : iterable of str, optional
        Run only these steps / leave these out (names of :data:`STEP_NAMES`).
    scenarios_dir : path, optional
        Folder of the paper's scenario files (see :func:`find_scenarios_dir`).
    report : bool
        Write ``report.html`` (:func:`loiter.report.write_report`).
    progress : bool or callable
        Progress lines (default: on standard error); a callable receives each line.
    settings : Settings, optional
        Overrides the sizes of ``quick`` (tests use tiny ones).
    """
    all_steps = steps()
    known = [s.name for s in all_steps]
    names = list(only) if only else list(known)
    bad = [n for n in [*names, *skip] if n not in known]
    if bad:
        raise ConfigError(f"unknown step(s) {', '.join(bad)}; the steps are {', '.join(known)}")
    names = [n for n in known if n in names and n not in set(skip)]
    settings = settings or Settings.for_mode(quick)
    say = progress if callable(progress) else (_echo if progress else (lambda _m: None))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(out=out.resolve(), out_arg=str(out_dir), settings=settings,
               scenarios=find_scenarios_dir(scenarios_dir), bars=progress is True and sys.stderr.isatty())
    t_start = time.perf_counter()
    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "tool": "loiter reproduce",
        "command": shlex.join(["loiter", "reproduce", "--out", str(out_dir)] + (["--quick"] if settings.quick else [])
                              + [a for n in (only or []) for a in ("--only", n)]
                              + [a for n in skip for a in ("--skip", n)]),
        "mode": "quick" if settings.quick else "full",
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "loiter_version": version(),
        "paper": "Output Stabilization of Military UAV in the Unobservable Case",
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "packages": package_versions(),
        "settings": _clean(dataclasses.asdict(settings)),
        "sizes": sizes_summary(settings),
        "scenarios_dir": str(ctx.scenarios),
        "steps": [],
    }
    say(f"loiter reproduce: {len(names)} step(s) into {out} ({manifest['mode']} mode)")
    for i, step in enumerate(s for s in all_steps if s.name in names):
        rec = {"name": step.name, "title": step.title, "status": "ok", "command": None, "params": {}, "seeds": {},
               "outputs": [], "numbers": {}, "tables": {}}
        if step_sizes(step.name, settings):
            rec["sizes"] = step_sizes(step.name, settings)
        tag = f"[{i + 1:2d}/{len(names)}] {step.name:<12}"
        say(f"{tag} running ...")
        t0 = time.perf_counter()
        try:
            result = step.run(ctx, rec)
            if result is not None:
                rec["numbers"] = _clean(result)
        except StepSkipped as exc:
            rec["status"], rec["reason"] = "skipped", str(exc)
        except Exception as exc:  # one failing step must not lose the others
            rec["status"], rec["error"] = "failed", f"{type(exc).__name__}: {exc}"
            say(traceback.format_exc().rstrip())
        rec["wall_time_s"] = time.perf_counter() - t0
        ctx.records[step.name] = rec
        manifest["steps"].append(_clean(rec))
        state = {"ok": "ok", "skipped": f"skipped: {rec.get('reason')}", "failed": f"FAILED: {rec.get('error')}"}
        say(f"{tag} {state[rec['status']]} ({rec['wall_time_s']:.1f} s)")
    manifest["wall_time_s"] = time.perf_counter() - t_start
    manifest["failed_steps"] = [r["name"] for r in manifest["steps"] if r["status"] == "failed"]
    manifest["skipped_steps"] = [r["name"] for r in manifest["steps"] if r["status"] == "skipped"]
    write_manifest(manifest, out)
    if report:
        from .report import write_report

        path = write_report(out, manifest)
        say(f"wrote {path}")
        manifest["report"] = {"html": path.name}
        manifest["total_wall_time_s"] = time.perf_counter() - t_start
        write_manifest(manifest, out)
    say(f"wrote {out / MANIFEST} in {time.perf_counter() - t_start:.1f} s"
        + (f"; failed: {', '.join(manifest['failed_steps'])}" if manifest["failed_steps"] else ""))
    return manifest


def write_manifest(manifest: dict, out_dir: str | Path) -> Path:
    """Write ``manifest.json`` atomically (strict JSON: non-finite numbers become null)."""
    return atomic_write(Path(out_dir) / MANIFEST, json.dumps(_clean(manifest), indent=2, allow_nan=False) + "\n")


def load_manifest(out_dir: str | Path) -> dict:
    """Read ``OUT/manifest.json``."""
    return json.loads((Path(out_dir) / MANIFEST).read_text())
