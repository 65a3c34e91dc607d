"""The 6-DOF comparison's tables and figure, from its dataset (part of
:mod:`loiter.aircraft.compare`): :func:`render_markdown`, :func:`figure`, :func:`to_dataframe`,
:func:`write_outputs`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from .compare_cells import MODELS
from .compare_dataset import SUMMARY_FIELDS


def _fmt(x: float, kind: str = "m") -> str:
    if math.isnan(x):
        return "n/a"
    if math.isinf(x):
        return "—"
    if kind == "frac":
        return f"{x:.2f}"
    if kind == "s":
        return f"{x:.0f}"
    return f"{x:.2f}" if x < 10 else (f"{x:.1f}" if x < 100 else f"{x:.0f}")


def render_markdown(ds: xr.Dataset) -> str:
    """The comparison as Markdown: one table per scenario, a row per law and observer, the Dubins
    model and the aircraft side by side."""
    tol = f"{ds.attrs['tolerance'] * 100:g} %"
    cap = f"{ds.attrs['capture_tolerance'] * 100:g} %"
    ac = ds.attrs.get("aircraft", "aircraft")
    desc = dict(line.split(": ", 1) for line in ds.attrs.get("scenario_descriptions", "").splitlines() if ": " in line)
    lines = [(f"Suite `{ds.attrs['suite_name']}`, {ds.attrs['mode']} mode: {ds.sizes['run']} starts per cell on "
              f"each model, tolerance {tol} of R (capture {cap}), loiter {ds.attrs['loiter_version']}."), "",
             (f"fail: fraction of runs that do not hold {tol} of R to the end (capture: {cap}); t50: median time "
             "from which they do (— : more than half never do); err: |range - R| over the last revolutions, "
             "mean and max, median over the runs (worst: the worst run's max); ratio: "
             f"{ac} mean err / Dubins mean err; sign ch./min: sign changes of the turn command per minute; "
             "bank: RMS of the roll minus the bank commanded, "
             "alt: largest altitude deviation, over the same window."), ""]
    head = (f"| law | observer | Dubins fail {tol} | Dubins t50 [s] | Dubins err mean / max [m] | {ac} fail {tol} "
            f"| {ac} fail {cap} | {ac} t50 [s] | {ac} err mean / max [m] | {ac} worst [m] | ratio "
            f"| sign ch./min Dubins / {ac} | bank [deg] | alt [m] |")
    rule = "|:---|:---|" + "---:|" * 12
    scen = ds.scenario.values
    for name in dict.fromkeys(scen):
        idx = np.flatnonzero(scen == name)
        R, H = float(ds.loiter_radius.values[idx[0]]), float(ds.horizon.values[idx[0]])
        lines += [f"### {name}", "", f"{desc.get(name, '')} R = {R:g} m, horizon {H:g} s.".strip(), "", head, rule]
        for k in idx:
            s = {f: ds[f"summary_{f}"].values[k] for f in SUMMARY_FIELDS}
            d, j = 0, 1
            fail_d, fail_j = (_fmt(s["failed"][m], "frac") + ("" if s["flown"][m] == 1 else f" (†{1 - s['flown'][m]:.2f})")
                              + ("" if not s["not_step_converged"][m] > 0 else f" (‡{s['not_step_converged'][m]:.2f})")
                              for m in (d, j))
            row = [str(ds.law.values[k]), str(ds.observer.values[k]),
                   fail_d, _fmt(s["settle_time_median"][d], "s"),
                   f"{_fmt(s['steady_mean_error'][d])} / {_fmt(s['steady_max_error'][d])}",
                   fail_j, _fmt(s["capture_failed"][j], "frac"), _fmt(s["settle_time_median"][j], "s"),
                   f"{_fmt(s['steady_mean_error'][j])} / {_fmt(s['steady_max_error'][j])}",
                   _fmt(s["steady_worst_error"][j]), f"{float(ds.error_ratio.values[k]):.2f}",
                   f"{_fmt(s['sign_changes_per_min'][d])} / {_fmt(s['sign_changes_per_min'][j])}",
                   f"{np.nanmedian(ds.aircraft_roll_error_rms.values[k]):.1f}",
                   f"{np.nanmax(ds.aircraft_altitude_error_max.values[k]):.1f}"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    lines.append("(†x): a fraction x of the runs did not fly to the end: diverged, non-finite, lost its altitude "
                 "(the aircraft) or left RK4's stability region even at dt/16 (the Dubins model's step check); "
                 "counted in fail, left out of the errors. (‡x): a fraction x of the Dubins runs of a discontinuous law "
                 "or observer whose settle time the engine's step refinement does not resolve to a recording sample "
                 "down to dt/32 (docs/theory.md §6.1): neither converged nor failed, left out of t50.")
    return "\n".join(lines)


def figure(ds: xr.Dataset, path: str | Path, *, track_cell: int | None = None) -> Path:
    """One panel per scenario: the median steady error of every law and observer on both models
    (log scale); the last panel: the first run of ``track_cell`` (default: the fast law behind the
    paper's observer in the first scenario) on both models."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = list(dict.fromkeys(ds.scenario.values))
    fig, axes = plt.subplots(1, len(scen) + 1, figsize=(6.2 * len(scen) + 5.5, 5.6),
                             gridspec_kw={"width_ratios": [1.6] * len(scen) + [1.0]})
    ac = ds.attrs.get("aircraft", "aircraft")
    for ax, name in zip(axes, scen):
        idx = np.flatnonzero(ds.scenario.values == name)
        x = np.arange(idx.size)
        for m, (model, label) in enumerate((("dubins", "Dubins model"), ("jsbsim", f"6-DOF {ac}"))):
            vals = ds.summary_steady_mean_error.sel(model=model).values[idx]
            ax.bar(x + (m - 0.5) * 0.4, np.maximum(vals, 1e-3), 0.4, label=label, color=f"C{m}",
                   alpha=0.6 if model == "dubins" else 1.0, hatch="//" if model == "dubins" else None)
            bad = ds.summary_failed.sel(model=model).values[idx] > 0.5
            for xi, v, b in zip(x, vals, bad):
                if not b and np.isfinite(v):
                    ax.text(xi + (m - 0.5) * 0.4, max(v, 1e-3) * 1.15, "✓", ha="center", fontsize=8, color=f"C{m}")
        ax.set_yscale("log")
        top = np.nanmax(ds.summary_steady_mean_error.values[idx])
        ax.set_ylim(0.05, 4 * top if np.isfinite(top) and top > 0.05 else 10.0)
        ax.set_xticks(x, [f"{ds.law.values[k]}\n{ds.observer.values[k]}" for k in idx], rotation=90, fontsize=7)
        ax.set_ylabel("steady |range - R| [m], median over the runs")
        ax.set_title(f"{name}  (✓: half the runs or more hold {ds.attrs['tolerance'] * 100:g} % of R)", fontsize=10)
        ax.legend(fontsize=8)
    if track_cell is None:
        hit = np.flatnonzero((ds.law.values == "fast") & (ds.observer.values == "luenberger")
                             & (ds.scenario.values == scen[0]))
        track_cell = int(hit[0]) if hit.size else 0
    ax = axes[-1]
    R = float(ds.loiter_radius.values[track_cell])
    for m, (model, style, label) in enumerate((("dubins", "--", "Dubins model"), ("jsbsim", "-", f"6-DOF {ac}"))):
        ax.plot(ds.track_x.values[track_cell, m], ds.track_y.values[track_cell, m], style, lw=1, label=label)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(R * np.cos(t), R * np.sin(t), "k:", lw=1, label=f"loiter circle (R = {R:g} m)")
    ax.plot([0], [0], "rx")
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{ds.law.values[track_cell]} + {ds.observer.values[track_cell]}, "
                 f"{ds.scenario.values[track_cell]}: first start", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def to_dataframe(ds: xr.Dataset):
    """The summary as a :class:`pandas.DataFrame`, one row per cell and model (the CSV's content)."""
    import pandas as pd

    rows = []
    for k in range(ds.sizes["cell"]):
        for model in MODELS:
            row = {"scenario": str(ds.scenario.values[k]), "law": str(ds.law.values[k]),
                   "observer": str(ds.observer.values[k]), "model": model, "runs": ds.sizes["run"]}
            row.update({f: float(ds[f"summary_{f}"].sel(model=model).values[k]) for f in SUMMARY_FIELDS})
            row["error_ratio"] = float(ds.error_ratio.values[k])
            rows.append(row)
    return pd.DataFrame(rows)


def write_outputs(ds: xr.Dataset, out_dir: str | Path) -> list[Path]:
    """Write ``compare-6dof.nc``, ``.csv``, ``.md`` and ``.png`` to ``out_dir`` (each atomically but
    the figure)."""
    from .._io import atomic_write
    from ..results import write_netcdf

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    nc = write_netcdf(ds, out / "compare-6dof.nc")
    csv = out / "compare-6dof.csv"
    table = to_dataframe(ds)
    atomic_write(csv, lambda tmp: table.to_csv(tmp, index=False, float_format="%.6g"))
    md = atomic_write(out / "compare-6dof.md", render_markdown(ds))
    return [nc, csv, md, figure(ds, out / "compare-6dof.png")]
