#!/usr/bin/env python
"""Regenerate the paper's figures as PNG and PDF.

    python scripts/make_figures.py --quick            # every figure, small ensembles (105 s of CPU in all, 2026-12-16)
    python scripts/make_figures.py --paper --fig 4 7  # the paper's ensemble sizes
    python scripts/make_figures.py --paper --fig 4 7 --sampler exact --checkpoint-dir ckpt   # under the exact measure
    python scripts/make_figures.py --measures sequential exact --fig   # Figs. 4 and 7, both measures side by side
    python scripts/make_figures.py --paper --measures sequential exact --mu 0.4 0.6 --fig --checkpoint-dir ckpt
    python scripts/make_figures.py --out figures/

With ``--sampler NAME`` every figure's networks come from that independent-draw
sampler (default ``sequential``, the paper's builder); the files are named
``figNN_SIZE_NAME``.  ``--measures A B ...`` also writes ``measures_SIZE`` (+ its
JSON): P(f), sigma_f(z) and <beta>(f) of each sampler on the Fig. 4 / 7 ensembles.
With ``--checkpoint-dir`` an interrupted run resumes where it stopped.

Each figure's data summary is written beside it as JSON; each file is written
atomically (complete or absent).  The wall and CPU time of each figure and of the
whole run are printed.
"""

import argparse
import json
import os
import time

import matplotlib

matplotlib.use("Agg")

from granlp._atomic import atomic_savefig, atomic_write_text  # noqa: E402
from granlp.errors import GranlpError  # noqa: E402
from granlp.figures import FIGURES, measures, set_run_options  # noqa: E402


def _summary(data):
    out = {}
    for k, v in data.items():
        if isinstance(v, (int, float, str)) or v is None:
            out[str(k)] = v
        elif isinstance(v, (list, tuple)):
            out[str(k)] = [float(x) if isinstance(x, (int, float)) else str(x) for x in v]
        elif isinstance(v, dict):
            out[str(k)] = _summary(v)
        elif hasattr(v, "tolist") and getattr(v, "size", 0) <= 1000:
            out[str(k)] = v.tolist()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", dest="size", action="store_const", const="quick", default="quick",
                   help="small ensembles (default)")
    g.add_argument("--paper", dest="size", action="store_const", const="paper",
                   help="the paper's ensemble sizes (hours; use --checkpoint-dir)")
    ap.add_argument("--fig", type=int, nargs="*", default=sorted(FIGURES),
                    help=f"figures to make (default all: {sorted(FIGURES)}; none: --fig alone)")
    ap.add_argument("--sampler", default="sequential",
                    help="sampler of every figure's networks: sequential (default), exact, lp-vertex or qmodel")
    ap.add_argument("--measures", nargs="+", default=None, metavar="SAMPLER",
                    help="also draw Figs. 4 and 7 for these samplers side by side (measures_SIZE.png)")
    ap.add_argument("--mu", type=float, nargs="+", default=None,
                    help="with --measures: only these friction coefficients of Fig. 4 (0.2, 0.4, 0.6); "
                         "the file is then measures_SIZE_muA_B")
    ap.add_argument("--out", default="figures", help="output folder (default figures/)")
    ap.add_argument("--seed", type=int, default=None, help="seed (default: each figure's own fixed seed)")
    ap.add_argument("--workers", type=int, default=1, help="processes per ensemble (default 1; the result does not depend on it)")
    ap.add_argument("--checkpoint-dir", default=None, help="checkpoint every ensemble here; rerun the same command to resume")
    ap.add_argument("--progress", action="store_true", help="progress bars")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    try:
        set_run_options(workers=args.workers, checkpoint_dir=args.checkpoint_dir, progress=args.progress,
                        sampler=args.sampler)
    except GranlpError as e:
        ap.error(str(e))
    for n in args.fig:
        if n not in FIGURES:
            ap.error(f"no figure {n}; available: {sorted(FIGURES)}")
    T0, C0 = time.perf_counter(), time.process_time()
    kw = {} if args.seed is None else {"seed": args.seed}
    suffix = "" if args.sampler == "sequential" else f"_{args.sampler}"
    jobs = [(f"fig {n}", f"fig{n:02d}_{args.size}{suffix}", FIGURES[n], kw) for n in args.fig]
    if args.mu is not None and not args.measures:
        ap.error("--mu needs --measures")
    if args.measures:
        name = f"measures_{args.size}" + ("" if args.mu is None else "_mu" + "_".join(f"{m:g}" for m in args.mu))
        jobs.append(("measures", name, measures, dict(kw, samplers=tuple(args.measures), mus=args.mu)))
    for what, name, make, extra in jobs:
        t0, c0 = time.perf_counter(), time.process_time()
        fig, data = make(size=args.size, **extra)
        base = os.path.join(args.out, name)
        atomic_savefig(fig, base + ".png", dpi=130)
        atomic_savefig(fig, base + ".pdf")
        atomic_write_text(base + ".json", json.dumps(_summary(data), indent=1, default=str))
        print(f"{what}: {base}.png/.pdf ({time.perf_counter() - t0:.1f} s wall, "
              f"{time.process_time() - c0:.1f} s CPU)", flush=True)
    print(f"{len(jobs)} figures in {time.perf_counter() - T0:.1f} s wall, {time.process_time() - C0:.1f} s CPU "
          f"(worker processes not counted)", flush=True)


if __name__ == "__main__":
    main()
