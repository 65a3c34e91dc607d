"""Every number the README quotes appears in the report of the full `loiter reproduce` (slow: about
3 minutes; `make test-slow`). Timings (the README's "Speed" section) vary from run to run and are
printed by benchmarks/batch.py instead; they are left out."""

from __future__ import annotations

import html
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_numbers() -> set[str]:
    text = (ROOT / "README.md").read_text()
    body = re.sub(r"```.*?```", "", text, flags=re.S)
    body = body[: body.index("## Speed")] + body[body.index("## Layout"):]
    return set(re.findall(r"(?<![\w.])\d+\.\d+(?:e-?\d+)?", body))


def report_text(path: Path) -> str:
    raw = re.sub(r"data:[^\"']+", "", path.read_text())
    return html.unescape(re.sub(r"<[^>]+>", " ", raw))


def test_readme_has_numbers_to_check():
    assert len(readme_numbers()) > 30


@pytest.mark.slow
def test_every_readme_number_is_in_the_full_report(tmp_path):
    subprocess.run([sys.executable, "-m", "loiter", "reproduce", "--out", str(tmp_path)],
                   check=True, cwd=ROOT, capture_output=True, timeout=1800)
    text = report_text(tmp_path / "report.html")
    missing = sorted(n for n in readme_numbers() if n not in text)
    assert not missing, missing
