"""Contrast of the samplers on one polytope: ``granlp compare``.

For one geometry and contact law, each sampler (the faithful builder, the exact
builder, LP vertices, the uniform hit-and-run sampler, and the scalar q-model as the
baseline) draws an ensemble; the same observables are accumulated for all, and a
report (``report.md`` and ``report.html`` with the same content, two figures) is
written:

- ``alpha``: apparent tail exponent of ``P(f) ~ exp(-c f^alpha)`` (fit window stated);
- ``sigma_f``: standard deviation of ``f = C/<C(z)>``;
- ``<beta>`` at ``f = 1`` and ``f = 3`` (beads with ``|Q1-Q2|/(Q1+Q2) > 0.1``);
- ``K = <sxx>/<szz>`` of the mean stress (eq. 15) over the bottom half;
- the fraction of contacts at a Coulomb edge and the fraction open (``n = 0``);
- the cost per network (wall clock times the worker processes: core-seconds).

All statistics are over the bottom half of the piling, with delete-one-group
jackknife errors over networks (for the Markov-chain sampler, consecutive samples
are correlated: its errors are those of its thinned chain, see its diagnostics).
The report records how it was made (granlp version, command line, seeds, each
sampler's options, networks, wall and CPU time, date, platform), and says plainly
whether the uniform chains converged.

Examples
--------
>>> import granlp as gl
>>> from granlp.compare import compare, write_report
>>> pb = gl.Problem.create(gl.slab(10, 40), mu=0.3)
>>> res = compare(pb, counts={"sequential": 40, "qmodel": 40}, seed=2)
>>> path = write_report(res, "compare-report")      # doctest: +SKIP
"""

import datetime
import html
import os
import platform
import shlex
import sys
import time
import warnings

import numpy as np

from ._atomic import atomic_savefig, atomic_write_text
from ._version import __version__
from .diagnostics import convergence_verdict
from .ensemble import run_ensemble
from .observables import ChargeDistribution, CollectionProfile, ContactStatus, StressField
from .samplers import get_sampler
from .samplers.base import PROGRESS_DELAY  # the delay of run_ensemble's progress bars
from .validation import check_int

__all__ = ["compare", "write_report", "default_options", "describe_problem", "chain_verdict",
           "ComparisonResult", "QUICK", "PAPER", "SIZES", "DEFAULT_COUNTS", "RHAT_CONVERGED"]

#: Networks per sampler for ``granlp compare`` (and ``--quick``).
DEFAULT_COUNTS = {"sequential": 5000, "exact": 1000, "lp-vertex": 200, "uniform": 2000, "qmodel": 5000}
#: The ``--quick`` piling and ensemble sizes.
QUICK = {"width": 15, "depth": 100, "mu": 0.4,
         "counts": {"sequential": 2000, "exact": 300, "lp-vertex": 40, "uniform": 1000, "qmodel": 2000}}
#: The paper's piling (``--size paper``): 15 x 1000 at mu = 0.4, every sampler.
PAPER = {"width": 15, "depth": 1000, "mu": 0.4,
         "counts": {"sequential": 5000, "exact": 500, "lp-vertex": 200, "uniform": 1000, "qmodel": 2000}}
#: The presets of ``granlp compare --size``: piling and counts (``default``: the
#: piling given on the command line, 15 x 100 unless said).
SIZES = {"quick": QUICK, "default": {"counts": DEFAULT_COUNTS}, "paper": PAPER}
#: Largest split R-hat of a converged set of chains (the uniform sampler's default).
RHAT_CONVERGED = 1.01

_HEAD = ("sampler", "networks", "alpha (window)", "sigma_f", "<beta>(f=1)", "<beta>(f=3)", "K",
         "at Coulomb edge", "open", "s/network")

_METHODS = ("Errors: delete-one-group jackknife over networks (20 groups).  alpha: least-squares fit of "
            "ln P(f) to ln A - c f^alpha over the stated window.  sigma_f: standard deviation of "
            "f = C/<C(z)>.  <beta>: mean collection parameter of the beads with |Q1-Q2|/(Q1+Q2) > 0.1 "
            "in the bin of f.  K = <sxx>/<szz> of the mean stress of eq. (15).  All over the bottom half "
            "of the piling.  The q-model is scalar (no horizontal forces): K and contact statuses do not "
            "apply.  s/network: wall-clock seconds per network times the worker processes "
            "(core-seconds), verification by the shared checker included.")


def default_options(problem):
    """Sampler options used by :func:`compare` when none are given.

    The uniform chains measure their own burn-in and thinning (``thin=None``, a
    pilot run: :meth:`granlp.samplers.uniform.UniformSampler.prepare`), so that the
    stored networks are nearly independent; every preset stores at least 1000 of
    them, about what the R-hat test at 1.01 needs to pass on independent draws
    (:func:`granlp.diagnostics.rhat_noise_floor`).  Whether that converged is
    reported (R-hat, ESS).

    Parameters
    ----------
    problem : Problem
        The piling (the options are the same for every piling: the chains measure
        their schedule on it when they run).

    Returns
    -------
    dict
        Sampler name -> keyword arguments of its constructor.
    """
    return {"uniform": {"chains": 4, "thin": None}}


def describe_problem(problem):
    """A readable one-line description of a problem.

    Parameters
    ----------
    problem : Problem

    Returns
    -------
    str
        For example ``"15 x 100 slab, free surface, mu = 0.4, b = 0"``.
    """
    return problem.describe()


def chain_verdict(diagnostics, rhat_max=RHAT_CONVERGED, networks=None):
    """Deprecated: :func:`granlp.diagnostics.convergence_verdict` makes the line.

    Parameters
    ----------
    diagnostics : dict
        A chain sampler's diagnostics.
    rhat_max : float
        Largest split R-hat accepted as converged.
    networks : int, optional
        Ignored (the diagnostics hold ``chains`` and ``per_chain``).

    Returns
    -------
    converged : bool or None
        None when the chains could not be diagnosed.
    line : str
        :func:`granlp.diagnostics.convergence_verdict` of ``diagnostics``.
    """
    warnings.warn("granlp.compare.chain_verdict is deprecated: use granlp.diagnostics.convergence_verdict",
                  DeprecationWarning, stacklevel=2)
    d = dict(diagnostics)
    if "max_rhat" in d:
        d.setdefault("rhat_max", rhat_max)
        d["converged"] = bool(d["max_rhat"] == d["max_rhat"] and d["max_rhat"] <= d["rhat_max"])
    return (d["converged"] if "max_rhat" in d else None), convergence_verdict(d, label="chains")


class ComparisonResult:
    """Observables, costs and provenance of each sampler of a comparison.

    Made by :func:`compare`; written by :func:`write_report`.

    Parameters
    ----------
    problem : Problem
        The piling and contact law compared on.
    rows : list of dict
        One table row per sampler (keys: the table's column names, values: text).
    observables : dict
        Sampler name -> ``{"P", "beta", "stress", "contacts"}`` observables.
    notes : list of str
        Skipped samplers, chain verdicts, warnings the samplers raised.
    diagnostics : dict
        Sampler name -> ``{"converged": bool or None, "verdict": str, ...}`` for
        the Markov-chain samplers.
    provenance : dict
        How the comparison was made (version, command, seeds, options, times,
        date, platform).
    """

    def __init__(self, problem, rows, observables, notes, diagnostics=None, provenance=None):
        self.problem = problem
        self.rows = rows
        self.observables = observables
        self.notes = notes
        self.diagnostics = dict(diagnostics or {})
        self.provenance = dict(provenance or {})

    @property
    def title(self):
        """Readable title: ``"Sampler comparison: 15 x 100 slab, free surface, mu = 0.4, b = 0"``."""
        return f"Sampler comparison: {describe_problem(self.problem)}"

    def table(self):
        """The comparison table as Markdown.

        Returns
        -------
        str
        """
        lines = ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
        for r in self.rows:
            lines.append("| " + " | ".join(r[k] for k in _HEAD) + " |")
        return "\n".join(lines)

    def __repr__(self):
        return f"<ComparisonResult: {describe_problem(self.problem)}; samplers {', '.join(r['sampler'] for r in self.rows)}>"


def _fmt(est, digits=3):
    v, e = float(est.value), float(est.error)
    if not np.isfinite(v):
        return "-"
    return f"{v:.{digits}f} ± {e:.{digits}f}" if np.isfinite(e) else f"{v:.{digits}f}"


def _command_line():
    argv = list(sys.argv)
    if not argv or argv[0] in ("", "-", "-c"):
        return "python (interactive, a string or standard input)"
    prog = os.path.basename(argv[0])
    if prog in ("granlp", "__main__.py", "cli.py") or prog.startswith("granlp"):
        argv[0] = "granlp"
    return shlex.join(argv)


def _seed_text(ss):
    ent = ss.entropy
    return f"SeedSequence(entropy={ent}, spawn_key={tuple(int(k) for k in ss.spawn_key)})"


def _platform():
    import numba
    import scipy

    return (f"{platform.platform()}, Python {platform.python_version()}, numpy {np.__version__}, "
            f"scipy {scipy.__version__}, numba {numba.__version__}, {os.cpu_count()} CPUs")


def _options_text(opts):
    if not opts:
        return "defaults"
    return ", ".join(f"{k}={v!r}" for k, v in opts.items())


def _child_cpu():
    """CPU seconds of this process's finished child processes (the worker pools)."""
    try:
        import resource
    except ImportError:  # pragma: no cover (not POSIX)
        return 0.0
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run_one(sampler, n, ss, obs, progress, workers, checkpoint):
    """Draw ``n`` networks into ``obs`` through :func:`granlp.run_ensemble`.

    Returns (ensemble result, wall s, CPU s of this process and its workers,
    warnings).  The networks, and so the observables, depend on ``ss`` only, not on
    ``workers``; with ``checkpoint`` the run saves its progress there and resumes
    from it.
    """
    t0, c0, k0 = time.perf_counter(), time.process_time(), _child_cpu()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = run_ensemble(sampler, obs, n, seed=ss, workers=workers, checkpoint=checkpoint,
                           resume=checkpoint is not None, progress=progress)
    cpu = time.process_time() - c0 + _child_cpu() - k0
    return res, time.perf_counter() - t0, cpu, list(caught)


def compare(problem, counts=None, seed=0, options=None, progress=False, command=None, workers=None,
            checkpoint_dir=None):
    """Run each sampler on ``problem`` and accumulate the comparison observables.

    Parameters
    ----------
    problem : Problem
        The piling and contact law.
    counts : dict, optional
        Sampler name -> networks (default :data:`DEFAULT_COUNTS`).  A sampler that
        is not available in this version of granlp is skipped with a note.
    seed : int
        Root seed.  The sampler at position ``k`` of :data:`DEFAULT_COUNTS`
        (sequential, exact, lp-vertex, uniform, qmodel; other names after them, in
        the order given) draws from ``SeedSequence(seed).spawn(k + 1)[k]``,
        whatever subset is run: a sampler's row is the same alone or with the others.
    options : dict, optional
        Sampler name -> keyword arguments of its constructor (default
        :func:`default_options`).
    progress : bool
        A progress bar per sampler (on standard error), shown only for a sampler
        that runs longer than :data:`PROGRESS_DELAY` seconds.
    command : str, optional
        The command line recorded in the provenance (default: this process's).
    workers : int, optional
        Processes per sampler (:func:`granlp.run_ensemble`; default: all cores); the
        networks and every figure of the result are the same for any number.
    checkpoint_dir : str or os.PathLike, optional
        Folder of one checkpoint per sampler (``<name>.ckpt``): each sampler's run
        saves its progress there and a later call with the same arguments resumes
        it (a finished sampler is not drawn again).

    Returns
    -------
    ComparisonResult
        Table rows, observables, notes, chain diagnostics and provenance.  No
        warning is issued: a sampler's warnings (for example the uniform chains'
        ``ConvergenceWarning``) become notes and chain verdicts.

    Examples
    --------
    >>> import granlp as gl
    >>> pb = gl.Problem.create(gl.slab(10, 40), mu=0.3)
    >>> res = compare(pb, counts={"sequential": 40, "qmodel": 40}, seed=2)
    >>> [r["sampler"] for r in res.rows]
    ['sequential', 'qmodel']
    """
    counts = dict(DEFAULT_COUNTS if counts is None else counts)
    workers = check_int("workers", workers, 1, allow_none=True) or os.cpu_count() or 1
    options = default_options(problem) if options is None else options
    order = list(DEFAULT_COUNTS) + [name for name in counts if name not in DEFAULT_COUNTS]
    children = np.random.SeedSequence(seed).spawn(len(order))
    seeds = [children[order.index(name)] for name in counts]
    rows, observables, notes, diagnostics, runs = [], {}, [], {}, []
    date = datetime.datetime.now(datetime.timezone.utc)
    T0, C0 = time.perf_counter(), time.process_time()
    if checkpoint_dir is not None:
        os.makedirs(checkpoint_dir, exist_ok=True)
    for ss, (name, n) in zip(seeds, counts.items()):
        try:
            cls = get_sampler(name)
        except ValueError as e:
            notes.append(f"{name}: skipped ({e})")
            continue
        sampler = cls(problem, **options.get(name, {}))
        obs = {"P": ChargeDistribution(), "beta": CollectionProfile(), "stress": StressField(),
               "contacts": ContactStatus(depth="bottom-half")}
        ckpt = None if checkpoint_dir is None else os.path.join(checkpoint_dir, f"{name}.ckpt")
        res, dt, dc, caught = _run_one(sampler, n, ss, obs, progress, workers, ckpt)
        obs, got = res.observables, res.count
        observables[name] = obs
        diag = res.diagnostics
        if isinstance(diag, dict) and ("max_rhat" in diag or "note" in diag):
            ok = bool(diag.get("converged")) if "max_rhat" in diag else None
            line = convergence_verdict(diag, label=f"{name} chains")
            if ok is False:
                line += f"; its row is not yet a sample of the {name} measure"
            diagnostics[name] = {"converged": ok, "verdict": line,
                                 **{k: diag[k] for k in ("max_rhat", "min_ess_bulk", "chains", "per_chain") if k in diag}}
            notes.append(f"{line}.")
        for w in caught:
            if getattr(w.category, "__name__", "") == "ConvergenceWarning" and name in diagnostics:
                continue  # said by the verdict
            notes.append(f"{name}: {w.category.__name__}: {w.message}")
        sopts = sampler.options() if hasattr(sampler, "options") else {}
        wall = max(float(res.elapsed), dt)  # a resumed run: the wall time of all its sessions
        runs.append({"sampler": name, "networks": got, "seed": _seed_text(ss), "options": sopts,
                     "wall_seconds": wall, "cpu_seconds": dc, "workers": workers,
                     "resumed": wall > dt + 1.0})
        fit = obs["P"].tail_fit()
        scalar = name == "qmodel"
        op, ed = obs["contacts"].fraction_open(), obs["contacts"].fraction_at_limit()
        K = obs["stress"].constitutive_fit(region="bottom-half", terms=("K",))["K"]
        beta = obs["beta"]
        j3 = np.searchsorted(beta.edges, 3.0, side="right") - 1
        rows.append({
            "sampler": name,
            "networks": str(got),
            "alpha (window)": (f"{fit.alpha:.2f} ± {fit.alpha_err:.2f} (f in [{fit.window[0]:.2g}, {fit.window[1]:.2g}])"
                               if np.isfinite(fit.alpha) and fit.window[1] > fit.window[0] else "- (tail too short)"),
            "sigma_f": _fmt(obs['P'].sigma_f(), 4),
            "<beta>(f=1)": _fmt(beta.at(1.0), 2),
            "<beta>(f=3)": _fmt(beta.at(3.0), 2) if beta.state["count"].sum(axis=0)[j3] >= 10 else "- (too few beads)",
            "K": "- (scalar model)" if scalar else _fmt(K, 4),
            "at Coulomb edge": "-" if scalar else _fmt(ed, 3),
            "open": "-" if scalar else _fmt(op, 3),
            "s/network": f"{wall * workers / max(got, 1):.4f}",
        })
    provenance = {
        "granlp": __version__,
        "command": command if command is not None else _command_line(),
        "seed": seed,
        "samplers": runs,
        "wall_seconds": time.perf_counter() - T0,
        "cpu_seconds": time.process_time() - C0,
        "date": date.strftime("%Y-%m-%d %H:%M UTC"),
        "platform": _platform(),
    }
    return ComparisonResult(problem, rows, observables, notes, diagnostics, provenance)


def _provenance_items(prov):
    """``(label, text)`` pairs of the provenance, in the report's order."""
    items = [("granlp", str(prov.get("granlp", "?"))),
             ("command", str(prov.get("command", "?"))),
             ("root seed", f"{prov.get('seed')} (the k-th sampler of sequential, exact, lp-vertex, uniform, qmodel "
                           "draws from SeedSequence(seed).spawn(k + 1)[k], alone or with the others; "
                           "each sampler's seed, options and times in the table below)")]
    items += [("total time", f"{prov.get('wall_seconds', float('nan')):.1f} s wall, "
                             f"{prov.get('cpu_seconds', float('nan')):.1f} s CPU"),
              ("date", str(prov.get("date", "?"))),
              ("platform", str(prov.get("platform", "?")))]
    return items


def _report_blocks(result):
    """The report's content, once: a list of blocks rendered to Markdown and HTML."""
    blocks = [("h1", result.title), ("table", _HEAD, [[r[k] for k in _HEAD] for r in result.rows]),
              ("p", _METHODS)]
    if result.notes:
        blocks += [("h2", "Notes"), ("ul", list(result.notes))]
    blocks += [("h2", "Figures"),
               ("img", "pf.png", "P(f) of each sampler, bottom half, log scale, with the mean field 4 f exp(-2f)"),
               ("img", "beta.png", "<beta>(f) of each sampler, bottom half")]
    blocks += [("h2", "How this report was made"), ("dl", _provenance_items(result.provenance))]
    runs = result.provenance.get("samplers", [])
    if runs:
        head = ("sampler", "networks", "wall s", "CPU s", "seed", "options")
        rows = [[r["sampler"], str(r["networks"]),
                 f"{r['wall_seconds']:.1f}" + (" (over resumed runs)" if r.get("resumed") else "")
                 + (f" on {r['workers']} workers" if r.get("workers", 1) > 1 else ""),
                 f"{r['cpu_seconds']:.1f}", r["seed"], _options_text(r["options"])] for r in runs]
        blocks.append(("table", head, rows, "provenance"))
    return blocks


def _markdown(blocks):
    out = []
    for b in blocks:
        kind = b[0]
        if kind == "h1":
            out.append(f"# {b[1]}")
        elif kind == "h2":
            out.append(f"## {b[1]}")
        elif kind == "p":
            out.append(b[1])
        elif kind == "ul":
            out.append("\n".join(f"- {x}" for x in b[1]))
        elif kind == "dl":
            out.append("\n".join(f"- **{k}**: {v}" for k, v in b[1]))
        elif kind == "table":
            head, rows = b[1], b[2]
            lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
            out.append("\n".join(lines))
        elif kind == "img":
            out.append(f"![{b[2]}]({b[1]})")
    return "\n\n".join(out) + "\n"


_CSS = ("body{font-family:sans-serif;max-width:72em;margin:1em auto;padding:0 1em;line-height:1.4}"
        "table{border-collapse:collapse;font-size:0.9em}td,th{border:1px solid #999;padding:3px 6px}"
        "th{background:#eee}td{text-align:right}td:first-child{text-align:left}"
        "img{max-width:48%;margin:0.5em 0.5%}dt{font-weight:bold}dd{margin:0 0 0.4em 1.5em}"
        "table.provenance td{text-align:left;font-size:0.9em}")


def _html(blocks):
    e = html.escape
    title = next(b[1] for b in blocks if b[0] == "h1")
    out = ["<!doctype html>", "<html lang='en'><head><meta charset='utf-8'>",
           f"<title>{e(title)}</title><style>{_CSS}</style></head><body>"]
    figs = []
    for b in blocks:
        kind = b[0]
        if kind != "img" and figs:
            out.append("<p>" + " ".join(figs) + "</p>")
            figs = []
        if kind == "h1":
            out.append(f"<h1>{e(b[1])}</h1>")
        elif kind == "h2":
            out.append(f"<h2>{e(b[1])}</h2>")
        elif kind == "p":
            out.append(f"<p>{e(b[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{e(x)}</li>" for x in b[1]) + "</ul>")
        elif kind == "dl":
            out.append("<dl>" + "".join(f"<dt>{e(k)}</dt><dd>{e(v)}</dd>" for k, v in b[1]) + "</dl>")
        elif kind == "table":
            head = "".join(f"<th>{e(h)}</th>" for h in b[1])
            body = "".join("<tr>" + "".join(f"<td>{e(v)}</td>" for v in r) + "</tr>" for r in b[2])
            cls = f" class='{b[3]}'" if len(b) > 3 else ""
            out.append(f"<table{cls}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif kind == "img":
            figs.append(f"<img src='{e(b[1])}' alt='{e(b[2])}' title='{e(b[2])}'>")
    if figs:
        out.append("<p>" + " ".join(figs) + "</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(result, out_dir, title=None):
    """Write ``report.md``, ``report.html`` and the figures ``pf.png``, ``beta.png``.

    Every file is written atomically (complete or absent).  Both reports hold the
    same content: title, table, methods, notes (chain
    verdicts), the two figures, and how the report was made (provenance).

    Parameters
    ----------
    result : ComparisonResult
        From :func:`compare`.
    out_dir : str or path
        Folder, created if missing.
    title : str, optional
        Replaces the default title (:attr:`ComparisonResult.title`).

    Returns
    -------
    str
        The path of ``report.md``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    sub = describe_problem(result.problem)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for name, obs in result.observables.items():
        obs["P"].plot(ax=ax, label=name, fmt="o-", ms=2, lw=0.8)
    ax.legend(fontsize=8)
    ax.set_title(f"P(f), bottom half\n{sub}", fontsize=10)
    atomic_savefig(fig, os.path.join(out_dir, "pf.png"), dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for name, obs in result.observables.items():
        obs["beta"].plot(ax=ax, label=name, ms=2, lw=0.8)
    ax.legend(fontsize=8)
    ax.set_title(r"$\langle\beta\rangle(f)$, $|Q_1-Q_2|/(Q_1+Q_2) > 0.1$, bottom half" + f"\n{sub}", fontsize=10)
    atomic_savefig(fig, os.path.join(out_dir, "beta.png"), dpi=120)
    plt.close(fig)
    blocks = _report_blocks(result)
    if title is not None:
        blocks[0] = ("h1", title)
    path = os.path.join(out_dir, "report.md")
    atomic_write_text(path, _markdown(blocks))
    atomic_write_text(os.path.join(out_dir, "report.html"), _html(blocks))
    return path
