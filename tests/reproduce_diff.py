"""Compare two ``loiter reproduce`` output folders: the numbers and tables of every step, every
netCDF file, and the numbers the two reports quote.

    python tests/reproduce_diff.py OUT_A OUT_B

Timings (wall times, ``*_time_s`` of the check itself, the law table's ``runtime_s``, the HJB
table's time column) differ from run to run and are left out. A netCDF file is compared byte for
byte; where the bytes differ, its data and attributes are compared (attributes that record a
time, a run time or the suite file's path left out) and the difference is printed. The commands
quoted on the report are left out of its numbers. Exits with 1 on any difference.
"""

from __future__ import annotations

import html
import json
import re
import sys
from pathlib import Path

#: keys whose values are timings of the run, not results
TIMINGS = {"wall_time_s", "dubins_check_time_s", "runtime_s", "created_utc", "total_wall_time_s"}


def _strip(v):
    if isinstance(v, dict):
        return {k: _strip(x) for k, x in v.items() if k not in TIMINGS}
    if isinstance(v, list):
        return [_strip(x) for x in v]
    return v


def step_numbers(out: Path) -> dict:
    m = json.loads((out / "manifest.json").read_text())
    res = {}
    for s in m["steps"]:
        tables = s.get("tables", {})
        if "hjb" in tables:  # its time column is a timing
            tables = dict(tables, hjb=dict(tables["hjb"], rows=[r[:3] + r[4:] for r in tables["hjb"]["rows"]]))
        res[s["name"]] = {"status": s["status"], "numbers": _strip(s.get("numbers", {})), "tables": tables,
                          "markdown": s.get("markdown")}
    return res


def report_text(out: Path) -> str:
    """The report's text (tags removed, white space collapsed), timings, commands and provenance left out."""
    raw = (out / "report.html").read_text()
    raw = re.sub(r"data:[^\"']+", "", raw)
    raw = raw[: raw.find('<section id="provenance">')] if '<section id="provenance">' in raw else raw
    raw = re.sub(r"Reproduce this step alone \([^)]*\)", "", raw)
    raw = re.sub(r"<pre><code>.*?</code></pre>", "", raw, flags=re.S)  # the commands: not results
    raw = re.sub(r'<p class="meta">.*?</p>', "", raw, flags=re.S)
    raw = re.sub(r'<table data-table="hjb.hjb">.*?</table>', "", raw, flags=re.S)  # its time column
    return re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", raw))).strip()


def report_numbers(out: Path) -> list[str]:
    """The numbers of :func:`report_text`."""
    return re.findall(r"[-+−]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", report_text(out))


def netcdf_diff(a: Path, b: Path) -> str | None:
    if a.read_bytes() == b.read_bytes():
        return None
    import xarray as xr

    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        skip = {"runtime_s", "created", "created_utc", "suite_path"}  # timings; where the suite file was read
        for ds in (da, db):
            for k in list(ds.attrs):
                if k in skip:
                    del ds.attrs[k]
        if da.identical(db):
            return "bytes differ, data and attributes identical (timings and the suite's path left out)"
        names = sorted(k for k in set(da.variables) | set(db.variables)
                       if k not in da.variables or k not in db.variables or not da[k].identical(db[k]))
        attrs = sorted(k for k in set(da.attrs) | set(db.attrs) if da.attrs.get(k) != db.attrs.get(k))
        return f"DIFFERENT: variables {names}, attributes {attrs}"


def main(a: str, b: str) -> int:
    A, B = Path(a), Path(b)
    bad = 0
    na, nb = step_numbers(A), step_numbers(B)
    for name in sorted(set(na) | set(nb)):
        for part in ("status", "numbers", "tables", "markdown"):
            x, y = (na.get(name) or {}).get(part), (nb.get(name) or {}).get(part)
            if x != y:
                bad += 1
                print(f"step {name}: {part} differ:\n  A: {json.dumps(x)[:800]}\n  B: {json.dumps(y)[:800]}")
    files = sorted(p.relative_to(A) for p in A.rglob("*.nc") if "chunks" not in p.parts)
    for rel in files:
        if not (B / rel).is_file():
            bad += 1
            print(f"{rel}: missing in B")
            continue
        d = netcdf_diff(A / rel, B / rel)
        print(f"{rel}: {'bitwise identical' if d is None else d}")
        bad += bool(d and d.startswith("DIFFERENT"))
    ra, rb = report_numbers(A), report_numbers(B)
    if ra != rb:
        import difflib

        bad += 1
        print("report numbers differ:")
        for line in difflib.unified_diff(ra, rb, lineterm="", n=2):
            print("  " + line)
    else:
        print(f"report: the same {len(ra)} numbers")
    ta, tb = report_text(A), report_text(B)
    if ta != tb:
        import difflib

        bad += 1
        print("report text differs (white space collapsed):")
        sm = difflib.SequenceMatcher(None, ta, tb, autojunk=False)
        for op, i1, i2, j1, j2 in [c for c in sm.get_opcodes() if c[0] != "equal"][:20]:
            print(f"  {op}: {ta[max(0, i1 - 40):i2 + 10]!r} -> {tb[max(0, j1 - 40):j2 + 10]!r}")
    else:
        print(f"report: the same text ({len(ta)} characters)")
    print("no difference" if not bad else f"{bad} difference(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
