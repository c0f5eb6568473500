"""Every paper figure regenerates in quick mode (105 s of CPU in all, measured 2026-12-16)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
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


def test_measures_figure_and_sampler_option(monkeypatch):
    """Figs. 4 and 7 under two measures, on tiny ensembles: every sampler's numbers
    are there and sensible, and the figures' sampler can be chosen (independent
    draws only)."""
    import matplotlib

    matplotlib.use("Agg")
    import granlp as gl
    from granlp.figures import paper

    monkeypatch.setitem(paper._FIG4, "quick", {0.2: (6, 16, 12), 0.4: (6, 16, 12)})
    monkeypatch.setitem(paper.RUN_OPTIONS, "sampler", "sequential")
    paper._fig4_cached.cache_clear()
    try:
        fig, data = paper.measures("quick", seed=99, samplers=("sequential", "exact"))
        assert sorted(data) == [0.2, 0.4] and len(fig.axes) >= 6
        for mu, per in data.items():
            assert sorted(per) == ["exact", "sequential"]
            for name, d in per.items():
                assert d["networks"] == 12 and 0.05 < d["sigma_f"] < 1.5, (mu, name, d)
        # a subset of the friction coefficients: the same ensembles (same streams)
        paper._fig4_cached.cache_clear()
        _, sub = paper.measures("quick", seed=99, samplers=("sequential",), mus=(0.4,))
        assert list(sub) == [0.4]
        np.testing.assert_equal(sub[0.4]["sequential"], data[0.4]["sequential"])  # (nan equals nan here)
        with pytest.raises(gl.InvalidParameterError, match="friction coefficients"):
            paper.measures("quick", seed=99, samplers=("sequential",), mus=(0.3,))
        # the figures' sampler: exact draws give the Fig. 4 numbers of the exact runs
        paper.set_run_options(sampler="exact")
        _, fig4 = paper.fig4("quick", seed=99)
        assert fig4[0.4]["sigma_f"] == data[0.4]["exact"]["sigma_f"]
        with pytest.raises(gl.InvalidParameterError, match="independent-draw sampler"):
            paper.set_run_options(sampler="uniform")
        with pytest.raises(gl.InvalidParameterError):
            paper.set_run_options(sampler="no-such")
    finally:
        paper._fig4_cached.cache_clear()
