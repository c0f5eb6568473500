"""Figures of Eloy & Clement (1997), one function each.

Sizes: ``"quick"`` runs in about a minute on one core; ``"paper"`` uses the paper's
geometries and ensemble sizes (stated in each docstring).
"""

import functools
import inspect
import os

import numpy as np

from .._docstrings import fill_doc
from ..geometry import heap, slab
from ..observables import (
    ChargeDistribution,
    ChargeFluctuations,
    CollectionProfile,
    HeapBaseCharge,
    OverloadResponse,
    RedistributionDistribution,
    StressField,
)
from ..plotting import plot_f_map
from ..problem import Problem
from ..errors import InvalidParameterError
from ..samplers import get_sampler

__all__ = ["FIGURES", "RUN_OPTIONS", "set_run_options", "measures", "fig3", "fig4", "fig5", "fig7", "fig9", "fig10", "fig11", "fig12", "fig13", "fig14", "ensemble"]

SIZES = ("quick", "paper")


def _check_size(size):
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")


def _paper_figure(fn):
    """Decorator of the figure functions: their docstrings completed
    (:func:`granlp._docstrings.fill_doc`), and ``size`` checked before any work."""
    fill_doc(fn)
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def figure(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        _check_size(bound.arguments["size"])
        return fn(*args, **kwargs)

    return figure


#: How figure ensembles run (set with :func:`set_run_options`).
RUN_OPTIONS = {"workers": 1, "checkpoint_dir": None, "progress": False, "sampler": "sequential"}


def set_run_options(workers=None, checkpoint_dir=None, progress=None, sampler=None):
    """Workers, checkpoint folder and progress bars for the figures' ensembles.

    ``workers > 1`` runs each ensemble on a local process pool (the result does not
    depend on it); with a ``checkpoint_dir`` every ensemble checkpoints there and an
    interrupted figure resumes where it stopped.

    Parameters
    ----------
    workers : int, optional
        Processes per ensemble (1: in this process).
    checkpoint_dir : str, optional
        Folder of the ensembles' checkpoints.
    progress : bool, optional
        Progress bars.
    sampler : str, optional
        Name of the independent-draw sampler of every figure's networks
        (:func:`granlp.samplers.get_sampler`; default ``"sequential"``, the paper's
        faithful builder; ``"exact"``: the exact sequential measure).

    Raises
    ------
    InvalidParameterError
        An unknown sampler, or a Markov-chain sampler (whose networks are not
        independent draws).
    """
    if sampler is not None:
        cls = get_sampler(sampler)
        if cls.kind != "independent":
            raise InvalidParameterError(f"figures need an independent-draw sampler, not the {sampler!r} chains; "
                                        "choose sequential, exact, lp-vertex or qmodel")
        RUN_OPTIONS["sampler"] = sampler
    if workers is not None:
        RUN_OPTIONS["workers"] = int(workers)
    if checkpoint_dir is not None:
        RUN_OPTIONS["checkpoint_dir"] = str(checkpoint_dir)
    if progress is not None:
        RUN_OPTIONS["progress"] = bool(progress)


def _sampler(problem):
    """The figures' sampler (:data:`RUN_OPTIONS` ``["sampler"]``) on ``problem``."""
    return get_sampler(RUN_OPTIONS["sampler"])(problem)


def _stream(seed, k=0):
    """Child ``k`` of ``SeedSequence(seed)``: one independent stream per ensemble."""
    return np.random.SeedSequence(seed).spawn(k + 1)[k]


def ensemble(problem, count, seed, observables, sampler=None, label=None):
    """Accumulate ``observables`` over ``count`` networks of ``sampler`` (default: the
    sampler of :data:`RUN_OPTIONS`) with :func:`granlp.ensemble.run_ensemble` (streamed; network k
    from child k of ``seed``), using :data:`RUN_OPTIONS`.  Returns the observables
    (filled copies, in the order given).

    Parameters
    ----------
    problem : Problem
        The piling.
    count : int
        Networks.
    seed : int or SeedSequence
        Root of the networks' streams.
    observables : sequence of Observable
        Empty templates.
    sampler : Sampler, optional
        Default: the sampler of :data:`RUN_OPTIONS` (the faithful builder unless
        :func:`set_run_options` said otherwise).
    label : str, optional
        Name of the checkpoint file.

    Returns
    -------
    list of Observable
        Filled copies, in the order given.
    """
    from ..ensemble import run_ensemble

    sampler = _sampler(problem) if sampler is None else sampler
    obs = {f"{k}_{o.name}": o for k, o in enumerate(observables)}
    ckpt = None
    if label and sampler.name != "sequential":
        label = f"{label}_{sampler.name}"
    if RUN_OPTIONS["checkpoint_dir"] and label:
        os.makedirs(RUN_OPTIONS["checkpoint_dir"], exist_ok=True)
        ckpt = os.path.join(RUN_OPTIONS["checkpoint_dir"], f"{label}.ckpt")
    res = run_ensemble(sampler, obs, count, seed=seed, workers=RUN_OPTIONS["workers"],
                       checkpoint=ckpt, resume=ckpt is not None, progress=RUN_OPTIONS["progress"])
    return tuple(res[name] for name in obs)


@_paper_figure
def fig3(size="quick", seed=3, mus=(0.2, 0.4, 0.6)):
    """Fig. 3: grey maps of ``f = C/<C(z)>`` for one 50 x 100 network at three mu.

    The paper's caption gives mu = 0.2, 0.4, 0.6 (its text says 0.1, 0.4, 0.6); both
    sizes draw the paper's 50 x 100 slab under a free surface with the figures'
    sampler (the faithful builder unless :func:`set_run_options` says otherwise;
    one network per mu: cheap).

    %(figure_parameters)s
    mus : sequence of float
        Friction coefficients, one panel each.

    %(figure_returns)s
        mu -> ``{"sigma_f", "max_f"}`` of the network drawn (bottom half).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(mus), figsize=(5 * len(mus), 6), constrained_layout=True)
    data = {}
    seeds = np.random.SeedSequence(seed).spawn(len(mus))
    for ax, mu, ss in zip(np.atleast_1d(axes), mus, seeds):
        nets = _sampler(Problem.create(slab(50, 100), mu)).draw(ss)
        fb = nets.f[0, nets.geometry.depth // 2:]
        data[mu] = {"sigma_f": float(np.nanstd(fb)), "max_f": float(np.nanmax(fb))}
        plot_f_map(nets, ax=ax, vmax=2.5, colorbar=ax is np.atleast_1d(axes)[-1])
        ax.set_title(f"mu = {mu:g}")
    fig.suptitle("Rescaled vertical charge f = C/<C(z)>, 50 x 100 cyclic slab (paper Fig. 3)")
    return fig, data


# -- Figs. 4, 7: P(f) and <beta>(f) from the same runs ------------------------------

_FIG4 = {
    # mu -> (width, depth, networks); the paper: 10,000 pilings of 15 x 1000, 15 x 2000 at mu = 0.2
    "paper": {0.2: (15, 2000, 10000), 0.4: (15, 1000, 10000), 0.6: (15, 1000, 10000)},
    "quick": {0.2: (15, 400, 300), 0.4: (15, 400, 300), 0.6: (15, 400, 300)},
}


def _fig4_runs(size, seed, sampler=None, mus=None):
    """``mu -> (P(f), <beta>(f), sigma_f(z))`` of the Fig. 4 / Fig. 7 ensembles of
    ``sampler`` (a name; default the figures' sampler), computed once per process;
    ``mus``: only these friction coefficients (each with its own stream, as in the
    whole figure)."""
    return _fig4_cached(size, seed, sampler or RUN_OPTIONS["sampler"], None if mus is None else tuple(mus))


@functools.lru_cache(maxsize=8)
def _fig4_cached(size, seed, name, mus=None):
    out = {}
    for k, (mu, (w, d, n)) in enumerate(_FIG4[size].items()):
        if mus is not None and mu not in mus:
            continue
        obs = (ChargeDistribution(), CollectionProfile(), ChargeFluctuations())
        pb = Problem.create(slab(w, d), mu)
        out[mu] = ensemble(pb, n, _stream(seed, k), obs, sampler=get_sampler(name)(pb), label=f"fig4_{size}_mu{mu}")
    return out


@_paper_figure
def fig4(size="quick", seed=4):
    """Fig. 4: ``P(f)`` on a log scale for mu = 0.2, 0.4, 0.6, bottom half of the slab,
    with the mean field ``4 f exp(-2 f)`` (eq. 9) dashed; inset: small forces,
    log-log.  Paper size: 10,000 pilings of 15 x 1000 (15 x 2000 at mu = 0.2);
    quick: 300 of 15 x 400.  The tail fit ``exp(-c f^alpha)`` over ``f >= 1.5`` is
    returned with its jackknife error.

    %(figure_parameters)s

    %(figure_returns)s
        mu -> tail fit (alpha and its error, c, window), sigma_f, normalisation.
    """
    import matplotlib.pyplot as plt

    runs = _fig4_runs(size, seed)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    inset = ax.inset_axes([0.58, 0.58, 0.38, 0.38])
    data = {}
    for mu, (P, _, sig) in runs.items():
        fit = P.tail_fit()
        w, d, n = _FIG4[size][mu]
        P.plot(ax=ax, mean_field=mu == min(runs), label=f"mu = {mu:g} ({n} x {w}x{d})")
        Pv, _ = P.pdf()
        ok = Pv > 0
        inset.loglog(P.centers[ok], Pv[ok], ".", ms=3)
        data[mu] = {"alpha": fit.alpha, "alpha_err": fit.alpha_err, "c": fit.c, "window": list(fit.window),
                    "sigma_f": float(P.sigma_f()), "normalisation": P.normalisation()}
    f = np.logspace(-2, 0.3, 50)
    inset.loglog(f, 4 * f * np.exp(-2 * f), "k--", lw=1)
    inset.set_xlabel("f", fontsize=8)
    inset.tick_params(labelsize=7)
    ax.set_ylim(1e-6, 3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Rescaled charge distribution, bottom half (paper Fig. 4)")
    return fig, data


@_paper_figure
def fig7(size="quick", seed=4):
    """Fig. 7: ``<beta>(f)`` for mu = 0.2, 0.4, 0.6, beads with
    ``|Q1 - Q2|/(Q1 + Q2) > 0.1``, the same runs as Fig. 4.

    %(figure_parameters)s

    %(figure_returns)s
        mu -> ``<beta>`` at f = 1 and 3, over all kept beads, and the kept fraction.
    """
    import matplotlib.pyplot as plt

    runs = _fig4_runs(size, seed)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    data = {}
    for mu, (_, B, _) in runs.items():
        B.plot(ax=ax, label=f"mu = {mu:g}")
        data[mu] = {"beta_f1": B.at(1.0).value, "beta_f3": B.at(3.0).value, "beta_all": B.overall().value,
                    "kept_fraction": B.kept_fraction()}
    ax.set_xlabel("f")
    ax.set_ylabel(r"$\langle\beta\rangle$")
    ax.legend()
    ax.set_title(r"Collection parameter, $|Q_1-Q_2|/(Q_1+Q_2) > 0.1$ (paper Fig. 7)")
    return fig, data


@_paper_figure
def measures(size="quick", seed=4, samplers=("sequential", "exact"), mus=None):
    """Figs. 4 and 7 under several measures: for each mu of Fig. 4 (one row each),
    ``P(f)`` on a log scale, ``sigma_f(z)`` and ``<beta>(f)`` of every sampler on
    the same Axes, from the Fig. 4 / Fig. 7 ensembles (same pilings, sizes and
    seed), with jackknife errors.  Default: the paper's faithful builder against
    the exact sequential measure (each ``p`` uniform in the interval that keeps a
    completion of the whole network).

    %(figure_parameters)s
    samplers : sequence of str
        Names of independent-draw samplers (:func:`granlp.samplers.get_sampler`).
    mus : sequence of float, optional
        Only these friction coefficients of Fig. 4 (default all: 0.2, 0.4, 0.6);
        each ensemble is the one of the whole figure (same piling, size and stream).

    %(figure_returns)s
        mu -> sampler -> apparent tail exponent ``alpha`` with its error, ``c`` and
        fit window (``P ~ exp(-c f^alpha)`` over ``f >= 1.5``), ``sigma_f`` of the
        bottom half, ``<beta>`` at f = 1 and 3 and over all kept beads (each with its
        jackknife error, ``*_err``), networks.
    """
    import matplotlib.pyplot as plt

    if mus is not None:
        bad = [m for m in mus if m not in _FIG4[size]]
        if bad or not len(mus):
            raise InvalidParameterError(f"mus must be among Fig. 4's friction coefficients {list(_FIG4[size])}, "
                                        f"got {list(mus)}")
        mus = [m for m in _FIG4[size] if m in mus]
    runs = {name: _fig4_runs(size, seed, name, mus) for name in samplers}
    mus = list(_FIG4[size]) if mus is None else mus
    fig, axes = plt.subplots(len(mus), 3, figsize=(15, 4.2 * len(mus)), constrained_layout=True, squeeze=False)
    data = {}
    for row, mu in zip(axes, mus):
        w, d, n = _FIG4[size][mu]
        data[mu] = {}
        for k, name in enumerate(samplers):
            P, B, sig = runs[name][mu]
            fit = P.tail_fit()
            P.plot(ax=row[0], mean_field=k == 0, label=name)
            sig.plot(ax=row[1], fmt=".", ms=2, label=name)
            B.plot(ax=row[2], label=name)
            sf, b1, b3, ball = P.sigma_f(), B.at(1.0), B.at(3.0), B.overall()
            data[mu][name] = {"alpha": fit.alpha, "alpha_err": fit.alpha_err, "c": fit.c, "window": list(fit.window),
                              "sigma_f": float(sf.value), "sigma_f_err": float(sf.error),
                              "beta_f1": float(b1.value), "beta_f1_err": float(b1.error),
                              "beta_f3": float(b3.value), "beta_f3_err": float(b3.error),
                              "beta_all": float(ball.value), "beta_all_err": float(ball.error),
                              "networks": int(P.n_networks)}
        row[0].set_title(f"P(f), bottom half, mu = {mu:g} ({n} x {w}x{d} each)")
        row[1].set_title(f"sigma_f(z), mu = {mu:g}")
        row[2].set_title(r"$\langle\beta\rangle(f)$, " + f"mu = {mu:g}")
        row[2].set_xlabel("f")
        for ax in row:
            ax.legend(fontsize=8)
    fig.suptitle("Figs. 4 and 7 under the measures of " + ", ".join(samplers))
    return fig, data


@_paper_figure
def fig5(size="quick", seed=5):
    """Fig. 5: ``Pi(q~)`` on a 25 x 100 slab at the bottom layer ``z = 100`` (index
    99), mu = 0.2 and 0.4.  Paper: ensemble size not stated, granlp uses 10,000;
    quick: 500.

    %(figure_parameters)s

    %(figure_returns)s
        mu -> observed support of ``Pi``.
    """
    import matplotlib.pyplot as plt

    n = 10000 if size == "paper" else 500
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    data = {}
    for k, mu in enumerate((0.2, 0.4)):
        (pi,) = ensemble(Problem.create(slab(25, 100), mu), n, _stream(seed, k), (RedistributionDistribution(depth=-1),), label=f"fig5_{size}_mu{mu}")
        pi.plot(ax=ax, flat=k == 0, label=f"mu = {mu:g}")
        data[mu] = {"support": pi.range()}
    ax.legend()
    ax.set_title("Redistribution fraction at z = 100, 25 x 100 (paper Fig. 5)")
    return fig, data


@_paper_figure
def fig9(size="quick", seed=9):
    """Fig. 9: ``<beta>(f)`` at mu = 0.2 for b = -1.275, 0, +1.275, bottom half of
    15 x 50 slabs.  Paper: 10,000 pilings each; quick: 500.

    %(figure_parameters)s

    %(figure_returns)s
        b -> ``<beta>`` over all kept beads and at f = 1.
    """
    import matplotlib.pyplot as plt

    n = 10000 if size == "paper" else 500
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    data = {}
    for k, b in enumerate((-1.275, 0.0, 1.275)):
        (B,) = ensemble(Problem.create(slab(15, 50), 0.2, b), n, _stream(seed, k), (CollectionProfile(),), label=f"fig9_{size}_b{b}")
        B.plot(ax=ax, label=f"b = {b:g}")
        data[b] = {"beta_all": B.overall().value, "beta_f1": B.at(1.0).value}
    ax.set_xlabel("f")
    ax.set_ylabel(r"$\langle\beta\rangle$")
    ax.legend()
    ax.set_title(r"Collection parameter with a friction bias, $\mu = 0.2$ (paper Fig. 9)")
    return fig, data


# -- Figs. 10, 11: response to a localized overload (w = 0, mu = 0.4) ------------------

def _overload_problem(ratio, width=60, depth=30, mu=0.4):
    return Problem.create(slab(width, depth, lid=1.0, overload=(width // 2, float(ratio)), weight=0.0), mu)


@_paper_figure
def fig10(size="quick", seed=10, ratio=10.0):
    """Fig. 10: (a) charge map of one realization under a localized overload
    ``dC0/C0 = ratio`` without gravity (60 x 30 slab, mu = 0.4); (b) the mean charge
    at depth z = 25.  Paper: ensemble size not stated; granlp uses 5,000 (quick 300).

    %(figure_parameters)s
    ratio : float
        The overload ``dC0/C0``.

    %(figure_returns)s
        ``kappa`` and its error (per layer).
    """
    import matplotlib.pyplot as plt

    pb = _overload_problem(ratio)
    n = 5000 if size == "paper" else 300
    (R,) = ensemble(pb, n, _stream(seed), (OverloadResponse(),), label=f"fig10_{size}")
    one = _sampler(pb).draw(np.random.SeedSequence(seed).spawn(1)[0])
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    plot_f_map(one, ax=a, vmax=float(np.nanpercentile(one.f, 99)))
    a.set_title(f"one realization, dC0/C0 = {ratio:g}, mu = 0.4, w = 0")
    R.plot_profile(25, ax=b)
    b.set_title(f"mean charge at depth z = 25 ({n} networks)")
    return fig, {"kappa": float(R.kappa().value), "kappa_err": float(R.kappa().error)}


@_paper_figure
def fig11(size="quick", seed=11, ratios=(50, 20, 10, 7, 5, 3, 2)):
    """Fig. 11: (a) ``C_max(z)`` for ``dC0/C0`` = 50 ... 2 with its linear fit; (b) the
    loss ``kappa`` against ``dC0/C0`` (mu = 0.4, 60 x 30 slab, w = 0).  Paper: size
    not stated; granlp uses 2,000 networks per ratio (quick 150).

    %(figure_parameters)s
    ratios : sequence of float
        The overloads ``dC0/C0``.

    %(figure_returns)s
        The ratios, ``kappa`` and its errors.
    """
    import matplotlib.pyplot as plt

    n = 2000 if size == "paper" else 150
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    ks, es = [], []
    for k, r in enumerate(ratios):
        (R,) = ensemble(_overload_problem(r), n, _stream(seed, k), (OverloadResponse(),), label=f"fig11_{size}_r{r}")
        R.plot_c_max(ax=a, label=f"dC0/C0 = {r:g}")
        kap = R.kappa()
        ks.append(float(kap.value))
        es.append(float(kap.error))
    a.set_yscale("log")
    a.legend(fontsize=7)
    b.errorbar(ratios, ks, yerr=es, fmt="o")
    b.set_xlabel("dC0/C0")
    b.set_ylabel(r"loss $\kappa = -dC_{\max}/dz$ (lid charge per layer)")
    return fig, {"ratios": list(ratios), "kappa": ks, "kappa_err": es}


# -- Figs. 12, 13, 14: the heap --------------------------------------------------------

@_paper_figure
def fig12(size="quick", seed=12, base=101):
    """Fig. 12: the charge on the floor under one heap of base 101, mu = 0.2.

    %(figure_parameters)s
    base : int
        Beads on the floor.

    %(figure_returns)s
        The largest floor charge (units of the bead weight).
    """
    import matplotlib.pyplot as plt

    nets = _sampler(Problem.create(heap(base), 0.2)).draw(np.random.SeedSequence(seed))
    g = nets.geometry
    x = g.x()[-1] - g.x()[-1][g.mask[-1]].mean()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    m = g.mask[-1]
    ax.bar(x[m], nets.charge[0, -1][m], width=0.9, color="0.4")
    ax.set_xlabel("horizontal position from the centre (bead diameters)")
    ax.set_ylabel("charge on the floor C (bead weights)")
    ax.set_title(f"One heap, base {base}, mu = 0.2 (paper Fig. 12)")
    return fig, {"max": float(nets.charge[0, -1][m].max())}


def _heap_runs(size, seed, base=101):
    """``(mu, b) -> (floor charge, stress eq. 15, contact stress)`` of the heap
    ensembles of the figures' sampler, computed once per process."""
    return _heap_cached(size, seed, base, RUN_OPTIONS["sampler"])


@functools.lru_cache(maxsize=4)
def _heap_cached(size, seed, base, name):
    n = 100000 if size == "paper" else 1000
    out = {}
    for k, (mu, b) in enumerate(((0.0, 0.0), (0.2, -1.275), (0.2, 0.0), (0.2, 1.275))):
        count = 1 if mu == 0.0 else n
        g = 1 if count == 1 else 20
        pb = Problem.create(heap(base), mu, b)
        obs = (HeapBaseCharge(groups=g), StressField(groups=g), StressField(groups=g, definition="contact"))
        out[(mu, b)] = ensemble(pb, count, _stream(seed, k), obs, sampler=get_sampler(name)(pb),
                                label=f"heap_{size}_mu{mu}_b{b}")
    return out


@_paper_figure
def fig13(size="quick", seed=13):
    """Fig. 13: mean charge on the floor of the heap (base 101) at mu = 0.2 for
    b = -1.275, 0, +1.275, and the frictionless heap (unique network).  Paper:
    100,000 pilings; quick: 1,000.  The dip (centre minus shoulders) is measured,
    not assumed.

    %(figure_parameters)s

    %(figure_returns)s
        (mu, b) -> dip (centre minus shoulders) with its error.
    """
    import matplotlib.pyplot as plt

    runs = _heap_runs(size, seed)
    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    data = {}
    for (mu, b), (H, _, _) in runs.items():
        H.plot(ax=ax, label=f"mu = {mu:g}" + (f", b = {b:g}" if mu else " (unique network)"))
        if H.n_networks > 1:
            d = H.dip()
            data[f"mu={mu},b={b}"] = {"dip": getattr(d, "value", d), "dip_err": getattr(d, "error", None)}
    ax.legend()
    ax.set_title("Charge under a 30 degree heap (paper Fig. 13)")
    return fig, data


@_paper_figure
def fig14(size="quick", seed=13):
    """Fig. 14: ``sxx/szz`` against ``(sxz/szz)^2`` of the mean stress (eq. 15) in the
    heap for b = -1.275, 0, +1.275 at mu = 0.2 (the Fig. 13 runs), with the fit of
    eq. (14), ``K + lambda (sxz/szz)^2``.  The data also hold the same fit of the
    contact (Love-Weber) stress (``contact_K``, ``contact_lambda``; not plotted), whose
    tangential terms have the opposite sign (:func:`granlp.equations.contact_stress`).

    %(figure_parameters)s

    %(figure_returns)s
        b -> K and lambda of eq. (14), for eq. (15) and the contact stress.
    """
    import matplotlib.pyplot as plt

    runs = _heap_runs(size, seed)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    data = {}
    for (mu, b), (_, S, Sc) in runs.items():
        if mu == 0.0:
            continue
        S.plot(ax=ax, label=f"b = {b:g}", ms=3)
        c = S.constitutive_fit()
        cc = Sc.constitutive_fit()
        data[f"b={b}"] = {"K": c["K"].value, "K_err": c["K"].error, "lambda": c["lambda"].value, "lambda_err": c["lambda"].error,
                          # the contact (Love-Weber) stress of the same forces (not plotted)
                          "contact_K": cc["K"].value, "contact_K_err": cc["K"].error,
                          "contact_lambda": cc["lambda"].value, "contact_lambda_err": cc["lambda"].error}
    ax.legend(fontsize=8)
    ax.set_title(r"Constitutive relation in the heap, $\mu = 0.2$ (paper Fig. 14)")
    return fig, data


#: Figure number -> function.
FIGURES = {3: fig3, 4: fig4, 5: fig5, 7: fig7, 9: fig9, 10: fig10, 11: fig11, 12: fig12, 13: fig13, 14: fig14}
