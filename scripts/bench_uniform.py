"""Benchmark of the uniform sampler: steps per second and effective samples per second.

Prints, for each piling size (default 15 x 50 and 25 x 100, mu = 0.4, free surface),
granlp's coordinate hit-and-run in the sheared coordinates (the default), the same
in plain ``p`` (``compensation = 0``), full-direction hit-and-run (layer-scaled),
and, if hopsy is installed, hopsy's coordinate hit-and-run on the same polytope
(``A p <= b`` from :func:`granlp.samplers.uniform.halfspaces`), in plain ``p`` and in
granlp's sheared coordinates.  Every sampler runs the same number of chains from the
same starting points (sequential-builder networks moved 10 % towards the frictionless
one) for the same number of steps; ESS is the smallest bulk ESS over the diagnosed
quantities (``C`` at the middle bead of the quarter-depth, middle and bottom layers;
the P(f) bins of the bottom half), divided by the CPU time of the sampling (compilation
excluded; CPU rather than wall time because the machine may be shared: wall time
is printed too).  R-hat is the largest rank-normalised split R-hat.  ``--disorder D``
runs the same on a piling with per-contact angles (uniform in ``[60 - D, 60 + D]``
degrees, ``--disorder-seed``), where the kernels run in their per-bead form.

The machine may be shared: timings can be perturbed by other jobs (run twice).

Usage::

    timeout 1200 python scripts/bench_uniform.py                 # both sizes
    timeout 600 python scripts/bench_uniform.py --sizes 15x50 --sweeps 400 --no-hopsy
    timeout 600 python scripts/bench_uniform.py --sizes 15x50 --disorder 3      # per-contact angles
    python scripts/bench_uniform.py --response [--disorder 3]                   # shear choice
    timeout 3000 python scripts/bench_uniform.py --schedules --sizes 15x50 --count 400  # fixed vs measured
    python scripts/bench_uniform.py --engines            # fitted vs charge coordinates vs cone engine, 4 sizes
    python scripts/bench_uniform.py --engines --sizes 15x200 --engine-list table --overrelax 0 0.9 0.98
    python scripts/bench_uniform.py --collective --sizes 15x50 15x200    # collective moves vs the default

``--engines`` runs the sampler itself (``UniformSampler.run_chains``, fixed schedule:
``--burn-sweeps`` sweeps, then ``--per`` states per chain over ``--sweeps`` sweeps) with
the table engine in fitted coordinates (the default, ``table``), the table engine in
the charge shear (the earlier default, ``table-charge``) and the cone engine (the
earlier method) from the same seed, on 15 x 50, 15 x 200, 15 x 1000 and 50 x 100 by
default; the cone engine only
where its estimated cost is below ``--cone-budget`` CPU seconds.  It prints the CPU
seconds per effective sample of the bottom layer's charges and of the P(f) bins, the
sweeps per effective sample, and the growth exponents with the number of beads.
``--overrelax A [A ...]`` runs every engine with each of these reflection
probabilities (``UniformSampler(overrelax=A)``), from the same seed in the same run
(default: the sampler's default only); ``--engine-list table table-charge`` leaves the
cone engine out.

``--schedules`` compares, on each size (and each ``--overrelax``), the fixed schedule of
earlier versions (thin one sweep, burn-in 100 sweeps) with the default, measured one (``thin=None``) for
``--count`` networks from the same seed, through ``UniformSampler.run``: CPU seconds of
the whole run (start, pilot, chains, verification, diagnostics), the verdict, and the
CPU seconds per effective sample (smallest bulk ESS).

``--collective`` runs the default sampler (table engine) and the same sampler with
collective moves mixed into every sweep (``granlp.samplers._collective``: exact Gibbs
steps along long-wavelength modes of ``u`` over whole rows or blocks of rows), from the
same seed in the same run, one state stored per ``--sweeps // --per`` sweeps: CPU
seconds per effective sample of the bottom-layer charges, of the charges at mid depth
and of the P(f) bins, sweeps per effective sample, and the chord lengths of the
collective directions against those of single-bead moves measured on the same states
(``--collective-specs`` chooses the mixtures).

hopsy is optional: ``pip install hopsy`` (PyPI; pulls PolyRound, optlang, arviz,
pandas, scikit-learn).
"""

import argparse
import itertools
import math
import time
import warnings

import numpy as np
from scipy import linalg

from granlp import Networks, Problem, slab
from granlp.check import check
from granlp.diagnostics import summarize
from granlp.samplers import _hitrun as H
from granlp.diagnostics import ConvergenceWarning
from granlp.samplers.uniform import DEFAULT_COMPENSATION, DIRECTIONS, UniformSampler, halfspaces

__all__ = ["shear_matrix", "response_decay", "granlp_run", "hopsy_run", "report", "schedule_run", "engine_run",
           "probe_ms_per_sweep", "engines_table", "chord_probe", "collective_run", "collective_table", "main"]


def response_decay(width, depth, mu, lam, depths=(2, 5, 10, 20, 50, 100), disorder=0.0, disorder_seed=0):
    """Largest ``|dC|`` per layer after a unit move ``du`` of the middle top bead.

    The linear response behind the choice of the shear ``lam`` (``dp = du + lam dC``):
    a move whose effect decays with depth is limited only by nearby contact laws.
    With ``disorder`` (degrees) the piling has per-contact angles and the response
    uses eq. (5) in its general form (``q1 = v1 + kappa p``).
    """
    pr = Problem.create(slab(width, depth, disorder=disorder, disorder_seed=disorder_seed), mu)
    s = UniformSampler(pr, compensation=lam)
    mask, ul, ur, cyclic, lid, w, _ = s._static
    vc = pr.vertex_coefficients
    D, W = mask.shape
    dC = np.zeros(D)
    resp = [np.zeros(mask.shape) for _ in range(4)]
    # the response is the layer recursion of the direction, as in the kernels
    from granlp.equations import vertex_base, vertex_split

    i0 = W // 2
    for z in range(D):
        for i in range(W):
            if z == 0:
                dQ1 = dQ2 = dS1 = dS2 = 0.0
            else:
                a, b = ul[z, i], ur[z, i]
                dQ1, dQ2 = resp[0][z - 1, a], resp[1][z - 1, b]
                dS1, dS2 = resp[2][z - 1, a], resp[3][z - 1, b]
            tau, kap, eS, eQ1, eQ2, eW = vc[z, i]
            v1, v2 = vertex_base.py_func(dQ1, dQ2, dS1, dS2, 0.0, tau, eS, eQ1, eQ2, eW)
            x = lam * (v1 + v2) + (1.0 if (z, i) == (0, i0) else 0.0)
            y1, y2 = vertex_split.py_func(dS1 + dS2, x)
            resp[0][z, i], resp[1][z, i], resp[2][z, i], resp[3][z, i] = v1 + kap * x, v2 - kap * x, y1, y2
        dC[z] = np.abs(resp[0][z] + resp[1][z]).max()
    return {z: float(dC[z]) for z in depths if z < D}


def shear_matrix(problem, lam):
    """``T`` with ``p = T u`` for granlp's sheared coordinates ``dp = du + lam dC`` (dense, unit lower-triangular)."""
    g = problem.geometry
    mask = np.ascontiguousarray(g.mask)
    idx = np.flatnonzero(mask.ravel())
    N = idx.size
    K = np.zeros((N, N))  # C_j = sum_k K_jk p_k + const, C_j the charge bead j passes down = receives + w
    out = [np.zeros(mask.shape) for _ in range(4)]
    zl = np.zeros(g.width)
    coef = H.bead_coefficients(problem)
    for k, flat in enumerate(idx):
        e = np.zeros(mask.size)
        e[flat] = 1.0
        H.forward(mask, np.ascontiguousarray(g.upper_left), np.ascontiguousarray(g.upper_right), zl, 0.0,
                  coef, e.reshape(mask.shape), *out)
        K[:, k] = (out[0] + out[1]).ravel()[idx]
    M = np.eye(N) - lam * K
    # the charge received by a bead depends only on the beads above it: M is unit lower-triangular
    return linalg.solve_triangular(M, np.eye(N), lower=True, unit_diagonal=True), M


def _diagnose(sampler, P, seconds, steps, cpu):
    """Diagnostics of p states ``P`` (chains, per, depth, width) via the sampler's quantities."""
    m, per = P.shape[:2]
    forces = [np.zeros(P.shape) for _ in range(4)]
    for c in range(m):
        for k in range(per):
            for a, b in zip(forces, sampler.forces(P[c, k])):
                a[c, k] = b
    flat = [a.reshape((-1,) + a.shape[2:]) for a in forces]
    nets = Networks(sampler.problem, *flat, sampler="uniform")
    rep = check(nets)
    q = {k: v.reshape(m, per) for k, v in sampler.traces(nets).items() if np.ptp(v) > 0}
    summ = summarize(q)
    ess = min(v["ess_bulk"] for v in summ.values())
    return {"seconds": seconds, "cpu_seconds": cpu, "steps": steps, "steps_per_second": steps / cpu,
            "min_ess": ess, "ess_per_second": ess / cpu, "max_rhat": max(v["rhat"] for v in summ.values()),
            "quantities": summ, "checker_ok": rep.ok, "nets": nets}


def _starts(problem, chains, seed):
    s = UniformSampler(problem)
    kids = np.random.SeedSequence(seed).spawn(chains)
    return [s.start_point(np.random.default_rng(k.spawn(1)[0]))[0] for k in kids]


def granlp_run(problem, direction, lam, chains, sweeps, per, seed, burn_sweeps=0):
    """granlp chains: ``sweeps`` x N steps per chain after ``burn_sweeps`` x N, ``per`` stored."""
    N = problem.n_beads
    thin = max(1, sweeps * N // per)
    s = UniformSampler(problem, chains=chains, thin=thin, burn_in=burn_sweeps * N, direction=direction,
                       compensation=lam)
    s._warm()
    mask, ul, ur, cyclic, lid, w, slopes = s._static
    bz, bi = (np.ascontiguousarray(a, dtype=np.int64) for a in np.nonzero(mask))
    scale = s._scale(mask)
    P = np.zeros((chains, per) + mask.shape)
    secs = cpu = 0.0
    for c, (p0, k) in enumerate(zip(_starts(problem, chains, seed), np.random.SeedSequence(seed + 1).spawn(chains))):
        rng = np.random.default_rng(k)
        p = p0.copy()
        t0, c0 = time.perf_counter(), time.process_time()
        H.run_chain(mask, ul, ur, cyclic, lid, w, slopes, scale, lam, bz, bi, DIRECTIONS[direction], rng, p,
                    s.burn_in, per, thin, s.refresh, P[c])
        secs += time.perf_counter() - t0
        cpu += time.process_time() - c0
    return _diagnose(s, P, secs, chains * (s.burn_in + per * thin), cpu)


def hopsy_run(problem, lam, chains, sweeps, per, seed, burn_sweeps=0, proposal="coordinate"):
    """hopsy's hit-and-run on ``A p <= b`` (``lam = 0``) or on the sheared ``A T u <= b``."""
    import hopsy

    N = problem.n_beads
    thin = max(1, sweeps * N // per) if proposal == "coordinate" else max(1, sweeps // per)
    A, b = halfspaces(problem)
    keep = np.tile([True, True, True, True, False, False], N)  # q >= 0 is implied by the cones at mu > 0
    A, b = A[keep], b[keep]
    T = Minv = None
    if lam:
        T, Minv = shear_matrix(problem, lam)
        A = A @ T
    prop = hopsy.UniformCoordinateHitAndRunProposal if proposal == "coordinate" else hopsy.UniformHitAndRunProposal
    s = UniformSampler(problem)
    mask = problem.geometry.mask
    P = np.zeros((chains, per) + mask.shape)
    secs = cpu = 0.0
    for c, p0 in enumerate(_starts(problem, chains, seed)):
        x0 = p0[mask] if T is None else Minv @ p0[mask]
        mc = hopsy.MarkovChain(hopsy.Problem(A, b), proposal=prop, starting_point=x0)
        rng = hopsy.RandomNumberGenerator(int(seed) * 1000 + c)
        t0, c0 = time.perf_counter(), time.process_time()
        if burn_sweeps:
            hopsy.sample(mc, rng, n_samples=1, thinning=burn_sweeps * N if proposal == "coordinate" else burn_sweeps)
        _, x = hopsy.sample(mc, rng, n_samples=per, thinning=thin)
        secs += time.perf_counter() - t0
        cpu += time.process_time() - c0
        x = x[0]
        if T is not None:
            x = x @ T.T
        P[c][:, mask] = x
    steps = chains * (per * thin + (burn_sweeps * N if proposal == "coordinate" else burn_sweeps))
    return _diagnose(s, P, secs, steps, cpu)


def schedule_run(problem, count, seed, **options):
    """``UniformSampler(problem, **options).run(count, seed)``: CPU and wall seconds and the diagnostics."""
    from granlp.diagnostics import convergence_verdict

    s = UniformSampler(problem, **options)
    s._warm()
    t0, c0 = time.perf_counter(), time.process_time()
    s.run(count, seed=seed)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    d = s.diagnostics
    return {"cpu_seconds": cpu, "seconds": wall, "verdict": convergence_verdict(d, "uniform chains"),
            "cpu_per_ess": cpu / d["min_ess_bulk"], "tuned": d.get("tuned")}


def engine_run(problem, engine, chains, sweeps, per, burn_sweeps, seed, overrelax=None):
    """The sampler's own chains with one engine and a fixed schedule; cost per effective sample.

    ``burn_sweeps`` sweeps discarded, then ``per`` states stored per chain, one every
    ``sweeps // per`` sweeps.  The diagnosed quantities are the charges of four beads of
    the bottom layer and the bottom half's P(f) bins; the CPU seconds are those of the
    chains (burn-in included, compilation excluded).  ``overrelax``: the
    probability of a reflected move (``UniformSampler(overrelax=...)``).

    Returns
    -------
    dict
        ``cpu_seconds``, ``ms_per_sweep``, ``max_rhat``, ``ess_charges`` and ``ess_bins``
        (smallest bulk ESS of each group), ``cpu_per_ess_charges``, ``cpu_per_ess_bins``,
        ``sweeps_per_ess`` (stored sweeps per effective sample, the worse group).
    """
    N = problem.n_beads
    D, W = problem.shape
    every = max(1, sweeps // per)
    beads = [(D - 1, i) for i in sorted({0, W // 4, W // 2, (3 * W) // 4})]
    label = engine
    engine, coordinates = ("table", "charge") if engine == "table-charge" else (engine, "auto")
    s = UniformSampler(problem, chains=chains, thin=every * N, burn_in=burn_sweeps * N, engine=engine, beads=beads,
                       overrelax=overrelax, coordinates=coordinates)
    s.shear() if s.engine_used == "table" else None  # fit the coordinates outside the timed chains
    s._warm()
    res = s.run_chains(per, seed=seed)
    d = res.diagnostics
    q = d["quantities"]
    ch = min(v["ess_bulk"] for k, v in q.items() if k.startswith("C["))
    bins = min(v["ess_bulk"] for k, v in q.items() if k.startswith("P("))
    cpu = d["cpu_seconds"]
    total_sweeps = chains * (burn_sweeps + per * every)
    return {"engine": label if label == "table-charge" else s.engine_used, "overrelax": s.overrelax, "cpu_seconds": cpu, "ms_per_sweep": 1e3 * cpu / total_sweeps,
            "max_rhat": d["max_rhat"], "ess_charges": ch, "ess_bins": bins,
            "cpu_per_ess_charges": cpu / ch, "cpu_per_ess_bins": cpu / bins,
            "sweeps_per_ess": chains * per * every / min(ch, bins)}


def _refl(a):
    """A reflection probability as printed (None: the sampler's default for its coordinates)."""
    return "default" if a is None else f"{a:g}"


def probe_ms_per_sweep(problem, engine, seed, sweeps=2, overrelax=None):
    """CPU milliseconds per sweep of one chain of ``engine`` over ``sweeps`` sweeps (compilation excluded)."""
    N = problem.n_beads
    s = UniformSampler(problem, chains=1, thin=N, burn_in=0, engine=engine, overrelax=overrelax)
    s._warm()
    st = s.start_chain(np.random.SeedSequence(seed))
    c0 = time.process_time()
    s.advance(st, 0, sweeps)
    return 1e3 * (time.process_time() - c0) / sweeps


def engines_table(sizes, mu, chains, sweeps, per, burn_sweeps, seed, cone_budget, overrelax=(None,),
                  engines=("table", "cone")):
    """Print the engines' cost per effective sample on each size and the growth exponents with N.

    Every engine of ``engines`` runs with every reflection probability of
    ``overrelax`` from the same seed; the cone engine only where a 2-sweep probe
    says it takes at most ``cone_budget`` CPU seconds.

    Returns
    -------
    dict
        ``{(width, depth): {(engine, overrelax): engine_run result}}``.
    """
    print(f"uniform sampler engines: mu = {mu}, {chains} chains, {burn_sweeps} burn-in sweeps, {per} stored per "
          f"chain over {sweeps} sweeps, seed {seed}; CPU s per effective sample (smallest bulk ESS of 4 bottom-layer "
          "charges / of the bottom half's P(f) bins), CPU of the chains incl. burn-in, one core", flush=True)
    print(f"  {'slab':>9s} {'engine':>6s} {'reflect':>7s} {'ms/sweep':>9s} {'s/ESS C':>9s} {'s/ESS P(f)':>10s} "
          f"{'ESS C':>7s} {'ESS P(f)':>8s} {'sweeps/ESS':>10s} {'R-hat':>6s} {'CPU s':>8s}")
    rows = {}
    for size in sizes:
        W, D = (int(x) for x in size.lower().split("x"))
        pr = Problem.create(slab(W, D), mu)
        out = {}
        for engine in engines:
            if engine == "cone" and any(k[0] == "table" for k in out):
                # estimate the cone engine's cost from a few sweeps before committing to it
                ms = probe_ms_per_sweep(pr, "cone", seed)
                est = ms * chains * (burn_sweeps + sweeps) / 1e3 * len(overrelax)
                if est > cone_budget:
                    print(f"  {W:>4d}x{D:<4d} {'cone':>6s} {'':>7s} {ms:9.1f}   (2 sweeps; not run: about "
                          f"{est:.0f} CPU s > --cone-budget {cone_budget:g})", flush=True)
                    continue
            for a in overrelax:
                r = engine_run(pr, engine, chains, sweeps, per, burn_sweeps, seed, overrelax=a)
                out[(r["engine"], a)] = r
                print(f"  {W:>4d}x{D:<4d} {r['engine']:>6s} {r['overrelax']:7.3g} {r['ms_per_sweep']:9.1f} "
                      f"{r['cpu_per_ess_charges']:9.3g} {r['cpu_per_ess_bins']:10.3g} {r['ess_charges']:7.1f} "
                      f"{r['ess_bins']:8.1f} {r['sweeps_per_ess']:10.3g} {r['max_rhat']:6.3f} "
                      f"{r['cpu_seconds']:8.1f}", flush=True)
        for a in overrelax:
            if ("cone", a) in out and ("table", a) in out:
                c, t = out[("cone", a)], out[("table", a)]
                print(f"  {'':>9s} reflect {_refl(a)}, ratio cone / table: {c['ms_per_sweep'] / t['ms_per_sweep']:.2f} "
                      f"per sweep, {c['cpu_per_ess_charges'] / t['cpu_per_ess_charges']:.2f} per effective sample "
                      "of the charges", flush=True)
        for a in overrelax:
            if ("table-charge", a) in out and ("table", a) in out:
                c, t = out[("table-charge", a)], out[("table", a)]
                print(f"  {'':>9s} reflect {_refl(a)}, ratio charge shear / fitted coordinates (table engine): "
                      f"{c['ms_per_sweep'] / t['ms_per_sweep']:.2f} per sweep, CPU s per effective sample "
                      f"{c['cpu_per_ess_charges'] / t['cpu_per_ess_charges']:.2f} (charges), "
                      f"{c['cpu_per_ess_bins'] / t['cpu_per_ess_bins']:.2f} (P(f) bins)", flush=True)
        for engine in engines:
            base = out.get((engine, overrelax[0]))
            for a in overrelax[1:]:
                r = out.get((engine, a))
                if base is not None and r is not None:
                    print(f"  {'':>9s} {engine}, reflect {_refl(a)} / {_refl(overrelax[0])}: CPU s per ESS "
                          f"{r['cpu_per_ess_charges'] / base['cpu_per_ess_charges']:.2f} (charges), "
                          f"{r['cpu_per_ess_bins'] / base['cpu_per_ess_bins']:.2f} (P(f) bins)", flush=True)
        rows[(W, D)] = out
    for key in sorted({k for out in rows.values() for k in out}):
        for W in sorted({w for w, _ in rows}):
            pts = [(w * d, rows[(w, d)][key]) for (w, d) in rows if w == W and key in rows[(w, d)]]
            if len(pts) >= 2:
                n = np.log([p[0] for p in pts])
                for k, label in (("ms_per_sweep", "ms per sweep"), ("cpu_per_ess_charges", "s per ESS (C)"),
                                 ("cpu_per_ess_bins", "s per ESS (P(f))"), ("sweeps_per_ess", "sweeps per ESS")):
                    slope = np.polyfit(n, np.log([p[1][k] for p in pts]), 1)[0]
                    print(f"  growth with N at width {W}, {key[0]}, reflect {_refl(key[1])}: {label} ~ N^{slope:.2f}")
    return rows


#: Mixtures of ``--collective`` (``CollectiveSampler(collective=...)``): moves per sweep
#: ("D": one per row), largest log2 of the rows of a block, largest mode along the width,
#: profile in depth (0 flat, 1 a sine bump).
COLLECTIVE_SPECS = ("D,0,0,1", "D,0,7,1", "D,9,2,1", "D,9,2,0")


def _spec(text, depth):
    n, lmax, mmax, prof = (x.strip() for x in text.split(","))
    n = depth * (int(n[:-1]) if n[:-1] else 1) if n.endswith("D") else int(n)
    return n, min(int(lmax), int(math.log2(depth))), int(mmax), int(prof)


def chord_probe(problem, P, spec, n_dir, seed):
    """Chords of collective directions and of single-bead moves on the stored states ``P`` (k, depth, width).

    For each state, ``n_dir`` directions drawn as the chains draw them
    (:func:`granlp.samplers._collective.draw_direction` with ``spec = (max_log2_rows,
    max_mode, profile)``) and ``n_dir`` single beads (row and column uniform): the
    exact chord of each line, no move.

    Returns
    -------
    coll : numpy.ndarray, shape (k n_dir, N_STAT)
        The collective directions' records (columns of ``_collective.N_STAT``).
    single : numpy.ndarray, shape (k n_dir, 2)
        Row and chord length (displacement of the bead's ``u``) of each single-bead line.
    """
    from granlp.samplers import _collective as CO

    s = UniformSampler(problem)
    mask, ul, ur, cyclic, lid, w, _ = s._static
    coef = H.bead_coefficients(problem, compact=True)
    lam = s.shear()
    grid = (mask, ul, ur, bool(cyclic), lid, w)
    D, W = mask.shape
    rng = np.random.default_rng(seed)
    coll, single = [], []
    for p in P:
        u = np.zeros((D, W))
        H.sheared_of_p(mask, ul, ur, lid, w, coef, lam, np.ascontiguousarray(p), u)
        f = tuple(np.zeros((D, W)) for _ in range(5))
        H.forward_sheared(mask, ul, ur, lid, w, coef, lam, u, 0, f)
        d = tuple(np.zeros((D, W)) for _ in range(5))
        for _ in range(n_dir):
            du = np.zeros((D, W))
            r, L, m = CO.draw_direction(spec, rng, du)
            CO.line_response(grid, coef, lam, du, r, d)
            tmin, tmax, zlo, zhi, glo, ghi = CO.line_chord(coef, f, d, r)
            coll.append([r, L, m, tmax - tmin, zlo - r, zhi - r, glo, ghi])
            du = np.zeros((D, W))
            r, i = int(rng.integers(D)), int(rng.integers(W))
            du[r, i] = 1.0
            CO.line_response(grid, coef, lam, du, r, d)
            tmin, tmax = CO.line_chord(coef, f, d, r)[:2]
            single.append([r, tmax - tmin])
    return np.array(coll), np.array(single)


def collective_run(problem, collective, chains, sweeps, per, burn_sweeps, seed):
    """The table engine's chains with ``collective`` moves (``(0, 0, 0, 0)``: the default sampler); fixed schedule.

    Diagnosed: the charges of four bottom-layer beads, of two beads at mid depth,
    and the bottom half's P(f) bins.  Every stored network passes the shared checker
    (``run_chains``).

    Returns
    -------
    dict
        ``cpu_seconds`` (chains incl. burn-in), ``ms_per_sweep``, ``max_rhat``, per group
        ``ess_*`` (smallest bulk ESS), ``cpu_per_ess_*`` and ``sweeps_per_ess_*``
        (stored sweeps over the ESS) for ``bottom``, ``mid``, ``bins``; ``stats`` (the
        collective moves' records), ``x`` (the stored ``p``, (chains, per, depth, width)).
    """
    from granlp.samplers._collective import CollectiveSampler

    N = problem.n_beads
    D, W = problem.shape
    every = max(1, sweeps // per)
    beads = [(D - 1, i) for i in sorted({0, W // 4, W // 2, (3 * W) // 4})] + [(D // 2, 0), (D // 2, W // 2)]
    s = CollectiveSampler(problem, collective=collective, chains=chains, thin=every * N, burn_in=burn_sweeps * N,
                          beads=beads)
    s._warm()
    res = s.run_chains(per, seed=seed)
    d = res.diagnostics
    q = d["quantities"]
    groups = {"bottom": f"C[{D - 1},", "mid": f"C[{D // 2},", "bins": "P("}
    cpu = d["cpu_seconds"]
    out = {"collective": collective, "cpu_seconds": cpu, "max_rhat": d["max_rhat"], "stats": s.move_stats,
           "ms_per_sweep": 1e3 * cpu / (chains * (burn_sweeps + per * every)), "x": res.x}
    for g, prefix in groups.items():
        e = min(v["ess_bulk"] for k, v in q.items() if k.startswith(prefix))
        out[f"ess_{g}"] = e
        out[f"cpu_per_ess_{g}"] = cpu / e
        out[f"sweeps_per_ess_{g}"] = chains * per * every / e
    return out


def _chord_summary(coll, single, D_W):
    """Lines of text: median chords by block length and mode against single-bead chords at the same rows."""
    lines = []
    sr, sc = single[:, 0], single[:, 1]
    for L in np.unique(coll[:, 1]):
        for mlo, mhi, label in ((0, 0, "m = 0"), (1, 2, "m = 1-2"), (3, 99, "m >= 3")):
            sel = (coll[:, 1] == L) & (coll[:, 2] >= mlo) & (coll[:, 2] <= mhi)
            if not sel.any():
                continue
            c = coll[sel]
            rows = c[:, 0]
            near = np.median(sc[(sr >= rows.min()) & (sr <= rows.max() + L - 1)]) if len(sc) else math.nan
            inside = np.mean((c[:, 5] >= 0) & (c[:, 5] < L))
            below = c[(c[:, 5] >= L), 5]
            g = np.nanmedian(np.r_[c[:, 6], c[:, 7]])
            lines.append(f"    L = {int(L):3d} rows, {label:7s}: {sel.sum():5d} lines, median chord {np.median(c[:, 3]):8.3g} "
                         f"(single bead, same rows: {near:8.3g}; ratio x sqrt(L W): {np.median(c[:, 3]) * math.sqrt(L * D_W) / near:5.2f}); tmax set inside the block {100 * inside:4.0f} %, "
                         f"below it {100 * len(below) / len(c):4.0f} % (median {np.median(below) if len(below) else 0:.0f} "
                         f"rows below r); binding law / charge: median {g:.2g}")
    return lines


def collective_table(sizes, mu, chains, sweeps, per, burn_sweeps, seed, specs=COLLECTIVE_SPECS, probe=20):
    """Print the cost per effective sample with collective moves against the default, same seed, same run.

    Returns
    -------
    dict
        ``{(width, depth): [collective_run results]}``, the default first.
    """
    print(f"collective moves: mu = {mu}, {chains} chains, {burn_sweeps} burn-in sweeps, {per} stored per chain over "
          f"{sweeps} sweeps, seed {seed}; CPU s per effective sample (smallest bulk ESS) of 4 bottom-layer charges, "
          "2 charges at mid depth, the bottom half's P(f) bins; CPU of the chains incl. burn-in; spec = (moves per "
          "sweep, max log2 rows, max mode, profile)", flush=True)
    print(f"  {'slab':>9s} {'spec':>16s} {'ms/sweep':>9s} {'s/ESS Cbot':>10s} {'s/ESS Cmid':>10s} {'s/ESS P(f)':>10s} "
          f"{'sw/ESS bot':>10s} {'sw/ESS mid':>10s} {'sw/ESS P(f)':>11s} {'R-hat':>6s} {'CPU s':>7s}", flush=True)
    rows = {}
    for size in sizes:
        W, D = (int(x) for x in size.lower().split("x"))
        pr = Problem.create(slab(W, D), mu)
        out = []
        for text in ("0,0,0,0",) + tuple(specs):
            spec = _spec(text, D)
            r = collective_run(pr, spec, chains, sweeps, per, burn_sweeps, seed)
            out.append(r)
            print(f"  {W:>4d}x{D:<4d} {str(spec):>16s} {r['ms_per_sweep']:9.2f} {r['cpu_per_ess_bottom']:10.3g} "
                  f"{r['cpu_per_ess_mid']:10.3g} {r['cpu_per_ess_bins']:10.3g} {r['sweeps_per_ess_bottom']:10.3g} "
                  f"{r['sweeps_per_ess_mid']:10.3g} {r['sweeps_per_ess_bins']:11.3g} {r['max_rhat']:6.3f} "
                  f"{r['cpu_seconds']:7.1f}", flush=True)
            if spec[0] > 0:
                b = out[0]
                print(f"  {'':>9s} ratio to the default, CPU s per ESS: bottom {r['cpu_per_ess_bottom'] / b['cpu_per_ess_bottom']:.2f}, "
                      f"mid {r['cpu_per_ess_mid'] / b['cpu_per_ess_mid']:.2f}, P(f) {r['cpu_per_ess_bins'] / b['cpu_per_ess_bins']:.2f}",
                      flush=True)
                if probe:
                    P = b["x"][:, -1]
                    coll, single = chord_probe(pr, P, spec[1:], probe * D // len(P), seed)
                    print(f"  {'':>9s} chords on the default chains' last states ({len(P)} states):", flush=True)
                    for line in _chord_summary(coll, single, W):
                        print(line, flush=True)
        rows[(W, D)] = out
    return rows


def report(name, r):
    ok = "" if r["checker_ok"] else "  (CHECKER: some networks violate the model)"
    print(f"  {name:44s} {r['steps_per_second']:10.3g} steps/s  min ESS {r['min_ess']:7.1f}  "
          f"{r['ess_per_second']:8.3g} ESS/s  max R-hat {r['max_rhat']:.3f}  (CPU {r['cpu_seconds']:.1f} s, "
          f"wall {r['seconds']:.1f} s){ok}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", nargs="+", default=None,
                    help="WIDTHxDEPTH (default 15x50 25x100; with --engines 15x50 15x200 15x1000 50x100)")
    ap.add_argument("--mu", type=float, default=0.4)
    ap.add_argument("--disorder", type=float, default=0.0,
                    help="geometric disorder d (degrees): every contact angle uniform in [60 - d, 60 + d]")
    ap.add_argument("--disorder-seed", type=int, default=1, help="seed of the contact angles (default 1)")
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--sweeps", type=int, default=500, help="sweeps (N coordinate steps) per chain, after burn-in")
    ap.add_argument("--burn-sweeps", type=int, default=100)
    ap.add_argument("--per", type=int, default=100, help="stored states per chain")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--no-hopsy", action="store_true")
    ap.add_argument("--full-hitrun-sweeps", type=int, default=None,
                    help="full-direction steps per chain (default: as many steps as 1/10 of the coordinate sweeps)")
    ap.add_argument("--schedules", action="store_true",
                    help="only compare the fixed schedule (thin 1 sweep) with the measured default (see --count)")
    ap.add_argument("--count", type=int, default=400, help="networks per run of --schedules (default 400)")
    ap.add_argument("--response", action="store_true",
                    help="only print the linear response |dC| vs depth for several shears (201 x 120 slab)")
    ap.add_argument("--engines", action="store_true",
                    help="only compare the table engine (default) with the cone engine (the earlier method) on "
                         "--sizes (default here 15x50 15x200 15x1000 50x100)")
    ap.add_argument("--cone-budget", type=float, default=3600.0,
                    help="with --engines: skip the cone engine where it would take more CPU seconds (default 3600)")
    ap.add_argument("--overrelax", type=float, nargs="+", default=[None],
                    help="with --engines or --schedules: reflection probabilities to compare in the same run "
                         "(default: the sampler's default)")
    ap.add_argument("--collective", action="store_true",
                    help="only compare collective moves mixed into the sweep with the default sampler on --sizes "
                         "(default here 15x50 15x200); --sweeps, --per, --burn-sweeps, --chains, --seed apply")
    ap.add_argument("--collective-specs", nargs="+", default=list(COLLECTIVE_SPECS),
                    help="with --collective: mixtures 'moves,max_log2_rows,max_mode,profile' (moves 'D': one per row "
                         "per sweep; profile 0 flat, 1 sine bump in depth)")
    ap.add_argument("--engine-list", nargs="+", choices=("table", "table-charge", "cone"),
                    default=["table", "table-charge", "cone"],
                    help="with --engines: the engines to run (default both)")
    args = ap.parse_args(argv)
    if args.engines:
        warnings.simplefilter("ignore", ConvergenceWarning)
        engines_table(args.sizes or ["15x50", "15x200", "15x1000", "50x100"], args.mu, args.chains, args.sweeps,
                      args.per, args.burn_sweeps, args.seed, args.cone_budget, overrelax=tuple(args.overrelax),
                      engines=tuple(args.engine_list))
        return 0
    if args.collective:
        warnings.simplefilter("ignore", ConvergenceWarning)
        collective_table(args.sizes or ["15x50", "15x200"], args.mu, args.chains, args.sweeps, args.per,
                         args.burn_sweeps, args.seed, specs=tuple(args.collective_specs))
        return 0
    args.sizes = args.sizes or ["15x50", "25x100"]
    if args.response:
        print(f"largest |dC| in a layer after a unit move of the middle top bead, 201 x 120 slab, mu = {args.mu}, "
              f"disorder {args.disorder} deg:")
        for lam in (0.0, 0.2, DEFAULT_COMPENSATION, 0.45, 0.5, 1 / math.sqrt(3), 0.6, 0.65):
            r = response_decay(201, 120, args.mu, lam, disorder=args.disorder, disorder_seed=args.disorder_seed)
            print(f"  lambda = {lam:.4f}: " + "  ".join(f"z={z}: {v:.3g}" for z, v in r.items()))
        return 0
    warnings.simplefilter("ignore", ConvergenceWarning)
    if args.schedules:
        print(f"uniform sampler schedules: mu={args.mu}, {args.chains} chains, {args.count} networks, seed {args.seed}")
        for size in args.sizes:
            W, D = (int(x) for x in size.lower().split("x"))
            pr = Problem.create(slab(W, D, disorder=args.disorder, disorder_seed=args.disorder_seed), args.mu)
            for a, (name, opts) in itertools.product(args.overrelax, (("fixed (1 sweep)", {"thin": pr.n_beads}),
                                                                      ("measured (default)", {}))):
                r = schedule_run(pr, args.count, args.seed, chains=args.chains, overrelax=a, **opts)
                print(f"  {W} x {D} reflect {_refl(a)} {name:16s} CPU {r['cpu_seconds']:7.1f} s (wall {r['seconds']:.1f} s), "
                      f"{r['cpu_per_ess']:.3g} CPU s per effective sample; {r['verdict']}"
                      + (f"; tuned {r['tuned']}" if r["tuned"] else ""), flush=True)
        return 0
    try:
        if args.no_hopsy:
            raise ImportError
        import hopsy  # noqa: F401
        have_hopsy = True
    except ImportError:
        have_hopsy = False
    print(f"uniform sampler benchmark: mu={args.mu}, disorder={args.disorder} deg, {args.chains} chains, {args.sweeps} sweeps/chain "
          f"after {args.burn_sweeps} burn-in sweeps, {args.per} stored/chain; ESS = smallest bulk ESS "
          "over C at beads and P(f) bins")
    for size in args.sizes:
        W, D = (int(x) for x in size.lower().split("x"))
        pr = Problem.create(slab(W, D, disorder=args.disorder, disorder_seed=args.disorder_seed), args.mu)
        N = pr.n_beads
        print(f"{W} x {D} ({N} beads):", flush=True)
        c = dict(chains=args.chains, per=args.per, seed=args.seed, burn_sweeps=args.burn_sweeps)
        report("granlp coordinate HR, sheared u (default)", granlp_run(pr, "coordinate", DEFAULT_COMPENSATION, sweeps=args.sweeps, **c))
        report("granlp coordinate HR, plain p", granlp_run(pr, "coordinate", 0.0, sweeps=args.sweeps, **c))
        fs = args.full_hitrun_sweeps or max(args.sweeps // 10, 1)
        report(f"granlp full HR, layer-scaled ({fs} x N steps)", granlp_run(pr, "hitrun", DEFAULT_COMPENSATION, sweeps=fs, **c))
        if have_hopsy:
            report("hopsy coordinate HR, plain p", hopsy_run(pr, 0.0, sweeps=args.sweeps, **c))
            report("hopsy coordinate HR, granlp's sheared u", hopsy_run(pr, DEFAULT_COMPENSATION, sweeps=args.sweeps, **c))
        else:
            print("  hopsy: not installed (pip install hopsy)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
