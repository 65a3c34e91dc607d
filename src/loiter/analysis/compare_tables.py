"""The comparison's tables: the summary as a :class:`~loiter.document.Document` (Markdown for the
command line and ``compare.md``, blocks for the report), as a data frame (``compare.csv``), and
the files ``loiter compare`` writes (see :mod:`loiter.analysis.compare` for the definitions)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import xarray as xr

from ..document import Block, Document, Table

__all__ = ["KEY_COLUMNS", "compare_document", "format_markdown", "to_dataframe", "write_outputs"]

#: per-cell summary variables of the dataset, in table order
SUMMARY_FIELDS = ("failed", "settle_time_median", "settle_time_p90", "capture_failed",
                  "capture_time_median", "steady_mean_error", "steady_max_error", "steady_worst_error",
                  "u_rms_ratio", "saturated_fraction", "sign_changes_per_min", "diverged",
                  "velocity_information", "final_velocity_error", "not_step_converged",
                  "capture_not_step_converged")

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
             "steady_mean_error": "_m", "steady_max_error": "_m", "steady_worst_error": "_m",
             "final_velocity_error": "_m_per_s"}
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
    if field == "velocity_error":
        return f"{x:.3f}"
    if field == "sign_changes_per_min":
        return f"{x:.1f}" if x < 100 else f"{x:.0f}"
    return f"{x:.2f}"


def compare_document(ds: xr.Dataset) -> Document:
    """The summary: one table per scenario, rows ``law / observer`` (see :mod:`loiter.analysis.compare`
    for the definitions; ``—`` is "not reached", ``n/a`` "no run to average")."""
    cols = _columns(ds)
    descriptions = dict(line.split(": ", 1) for line in ds.attrs.get("scenario_descriptions", "").splitlines()
                        if ": " in line)
    blocks = [
        Block("prose", f"Suite `{ds.attrs['suite_name']}`, {ds.attrs['mode']} mode: {ds.sizes['run']} starts per "
                       f"cell, tolerance {ds.attrs['tolerance'] * 100:g} % of R (capture "
                       f"{ds.attrs['capture_tolerance'] * 100:g} %), loiter {ds.attrs['loiter_version']}."),
        Block("prose", "fail: fraction of runs that do not stay within the tolerance until the end of the horizon; "
                       "t50/t90: median/90th percentile of the time from which they do, over all runs (— : not "
                       "reached); mean/max err: |rho - R| over the last revolutions, mean and max, median over "
                       "the runs; worst err: the worst run's max; u_rms/(v/R): RMS turn command over the loiter "
                       "rate; saturated: fraction of the time at the turn limit; sign ch./min: sign changes of "
                       "the turn command per minute; (†x): a fraction x of the runs diverged or became non-finite "
                       "(included in fail, left out of the other columns); (‡x): a fraction x of the runs, of a "
                       "discontinuous law or observer, whose status or settle time is not step-converged down "
                       "to dt / 32 (status not_step_converged, docs/theory.md §6.1: counted neither in fail nor in "
                       "t50/t90, kept in the other columns); on the capture band's fail column, the same for "
                       "that band (left out of its fail and t50)."),
    ]
    columns = tuple(KEY_COLUMNS) + tuple(t for _, t in cols)
    align = ("left",) * len(KEY_COLUMNS) + ("right",) * len(cols)
    fields = [f for f, _ in cols]
    unresolved_at = [(f"summary_{flag}", len(KEY_COLUMNS) + fields.index(fail)) for flag, fail in
                     (("not_step_converged", "failed"), ("capture_not_step_converged", "capture_failed"))]
    scen = ds["scenario"].values
    for name in dict.fromkeys(scen):
        idx = np.flatnonzero(scen == name)
        R = float(ds["loiter_radius"].values[idx[0]])
        H = float(ds["horizon"].values[idx[0]])
        desc = descriptions.get(name, "")
        blocks += [Block("heading", str(name)), Block("prose", f"{desc} R = {R:g} m, horizon {H:g} s.".strip())]
        rows = []
        for i in idx:
            obs = str(ds["observer"].values[i])
            row = [str(ds["law"].values[i]), obs if obs != "truth" else "truth (full state)"]
            row += [_fmt(f, float(ds[f"summary_{f}"].values[i])) for f, _ in cols]
            if float(ds["summary_diverged"].values[i]) > 0:
                row[len(KEY_COLUMNS)] += f" (†{float(ds['summary_diverged'].values[i]):.2f})"
            for flag, j in unresolved_at:  # each band's unresolved runs, on its fail column
                unresolved = float(ds[flag].values[i]) if flag in ds else 0.0
                if unresolved > 0:
                    row[j] += f" (‡{unresolved:.2f})"
            rows.append(tuple(row))
        blocks.append(Block("table", table=Table("", columns, tuple(rows), align)))
    blocks += _motion_blocks(ds)
    return Document(tuple(blocks))


def _motion_blocks(ds: xr.Dataset) -> list[Block]:
    """The estimated target motion of the cells whose observer estimates it (the moving-target
    observers): the velocity information and the velocity error at the end, per scenario; nothing
    when no cell has such an observer."""
    if "summary_velocity_information" not in ds:
        return []
    info = ds["summary_velocity_information"].values
    idx = np.flatnonzero(np.isfinite(info))
    if not idx.size:
        return []
    rows = tuple((str(ds["scenario"].values[i]), str(ds["law"].values[i]), str(ds["observer"].values[i]),
                  _fmt("failed", float(ds["summary_failed"].values[i])),
                  f"{info[i]:.3g}", _fmt("velocity_error", float(ds["summary_final_velocity_error"].values[i])))
                 for i in idx)
    return [Block("heading", "The estimated target motion"),
            Block("prose", "Cells whose observer estimates the target's motion: the velocity information at the "
                           "end of the horizon (λmin of the observer's information on the target velocity, the "
                           "other states marginalised out; normalised; median over the runs) and the error of the "
                           "estimated target velocity relative to the air (the target's velocity less the wind) "
                           "at the end, median over the runs (n/a: a target whose velocity changes)."),
            Block("table", table=Table("", ("scenario", "law", "observer", f"fail {ds.attrs['tolerance'] * 100:g}%",
                                            "velocity information",
                                            "velocity error [m/s]"), rows,
                                       ("left", "left", "left", "right", "right", "right")))]


def format_markdown(ds: xr.Dataset) -> str:
    """:func:`compare_document` as Markdown (the table of ``docs/compare.md``)."""
    return compare_document(ds).to_markdown() + "\n"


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
