"""The paper's figures, regenerated from ensembles.

Each figure is a function ``figN(size="quick"|"paper", seed=...)`` that draws the
ensemble it needs, computes the observables, and returns a matplotlib Figure (and
the numbers it shows, for the record).  ``scripts/make_figures.py`` is the command
that writes them as PNG and PDF.  matplotlib is imported only inside these functions.
:func:`measures` draws Figs. 4 and 7 for several samplers side by side (the faithful
builder against the exact sequential measure by default); :func:`set_run_options`
chooses the sampler of every figure.
"""

from .paper import FIGURES, RUN_OPTIONS, ensemble, measures, set_run_options, fig3, fig4, fig5, fig7, fig9, fig10, fig11, fig12, fig13, fig14

__all__ = ["FIGURES", "RUN_OPTIONS", "set_run_options", "ensemble", "measures", "fig3", "fig4", "fig5", "fig7", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14"]
