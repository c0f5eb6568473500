"""Every paper figure regenerates in quick mode (105 s of CPU in all, measured 2026-12-16)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from granlp.figures import FIGURES

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.figures
def test_make_figures_quick(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_figures.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=3600,  # a safety net only: minutes on a loaded machine
    )
    assert out.returncode == 0, out.stderr
    for n in FIGURES:
        for ext in ("png", "pdf"):
            p = tmp_path / f"fig{n:02d}_quick.{ext}"
            assert p.stat().st_size > 5000, p
        summary = json.loads((tmp_path / f"fig{n:02d}_quick.json").read_text())
        assert summary, f"figure {n} reports no numbers"
    fig4 = json.loads((tmp_path / "fig04_quick.json").read_text())
    # P(f) is normalised as in the paper: int P = int f P = 1 (up to the bins)
    for mu, d in fig4.items():
        a, b = d["normalisation"]
        assert abs(a - 1) < 0.01 and abs(b - 1) < 0.02, (mu, a, b)
