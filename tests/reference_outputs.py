"""Reference outputs of every sampler on every geometry, as sha256 digests.

The networks (forces and effort records) that fixed seeds give are part of granlp's
contract: a change of the code's structure must not change them.  ``CASES`` lists
small but representative runs (regular and disordered slabs, heaps, a lid, the
exact sampler's fallbacks and methods, LP vertices from both backends, uniform
chains, the q-model); :func:`digest` reduces one run to a hex string.

The digests depend on the numerical libraries too (a new release of numpy's
trigonometric functions or of a solver changes the last bits of a network), so they
are stored with the versions that made them (:func:`environment`); CI installs
those versions (``.ci/constraints.txt``).  Run as a script to print the digests of
the installed granlp, with the environment, as JSON::

    python tests/reference_outputs.py > tests/data/reference_digests.json
"""

import hashlib
import json
import platform
import sys
from importlib.metadata import version

import numpy as np

import granlp as gl


#: name -> (geometry factory, mu, bias, sampler name, sampler options, count, seed)
CASES = {
    "sequential-slab": (lambda: gl.slab(15, 60), 0.4, 0.0, "sequential", {}, 3, 1),
    "sequential-slab-mu0.1": (lambda: gl.slab(15, 200), 0.1, 0.0, "sequential", {}, 2, 2),
    "sequential-literal": (lambda: gl.slab(15, 10), 0.2, 0.0, "sequential", {"schedule": "literal"}, 2, 3),
    "sequential-heap-bias": (lambda: gl.heap(31), 0.2, 1.275, "sequential", {}, 2, 4),
    "sequential-lid-overload": (lambda: gl.slab(20, 15, lid=1.0, overload=(10, 10.0), weight=0.0), 0.4, 0.0,
                                "sequential", {}, 2, 5),
    "sequential-disorder": (lambda: gl.slab(15, 60, disorder=3.0, disorder_seed=1), 0.3, 0.0, "sequential", {}, 2, 6),
    "exact-slab-mu0.2": (lambda: gl.slab(15, 60), 0.2, 0.0, "exact", {}, 3, 7),
    # deep enough for the repair's band one layer higher (depth-3 windows): its certificates decide the networks
    "exact-slab-deep": (lambda: gl.slab(15, 300), 0.2, 0.0, "exact", {}, 2, 41),
    "exact-lid-rejections": (lambda: gl.slab(15, 30, lid=100.0), 0.2, 0.0, "exact", {}, 2, 8),
    "exact-certify": (lambda: gl.slab(15, 60), 0.4, 0.0, "exact", {"method": "certify"}, 2, 9),
    "exact-lp": (lambda: gl.slab(6, 8), 0.4, 0.0, "exact", {"method": "lp"}, 1, 10),
    "exact-redraw": (lambda: gl.slab(15, 60), 0.4, 0.0, "exact", {"fallback": "redraw"}, 2, 11),
    "exact-window2": (lambda: gl.slab(15, 40), 0.4, 0.0, "exact", {"window": 2}, 2, 12),
    "exact-heap": (lambda: gl.heap(31), 0.2, 0.0, "exact", {}, 2, 13),
    "exact-disorder": (lambda: gl.slab(15, 40, disorder=3.0, disorder_seed=2), 0.3, 0.0, "exact", {}, 2, 14),
    "lp-vertex-clarabel": (lambda: gl.slab(6, 8), 0.4, 0.0, "lp-vertex", {}, 2, 15),
    "lp-vertex-highs": (lambda: gl.slab(6, 8), 0.4, 0.0, "lp-vertex", {"backend": "highs"}, 2, 16),
    "lp-vertex-heap": (lambda: gl.heap(13), 0.3, 0.0, "lp-vertex", {}, 1, 17),
    "uniform-slab": (lambda: gl.slab(6, 10), 0.4, 0.0, "uniform",
                     {"chains": 2, "thin": 5, "burn_in": 20, "engine": "cone"}, 4, 18),
    "uniform-slab-table": (lambda: gl.slab(6, 10), 0.4, 0.0, "uniform", {"chains": 2, "thin": 60, "burn_in": 120},
                           4, 18),
    # the fitted coordinates and the row moves (the table engine's defaults on deeper slabs)
    "uniform-slab-fitted": (lambda: gl.slab(8, 20), 0.4, 0.0, "uniform",
                            {"chains": 2, "thin": 320, "burn_in": 1600, "coordinates": "fitted"}, 4, 22),
    "uniform-disorder": (lambda: gl.slab(6, 10, disorder=5.0, disorder_seed=3), 0.4, 0.0, "uniform",
                         {"chains": 2, "thin": 5, "burn_in": 20}, 4, 19),
    "uniform-heap": (lambda: gl.heap(13), 0.4, 0.0, "uniform", {"chains": 2, "thin": 5, "burn_in": 20}, 4, 20),
    "qmodel-slab": (lambda: gl.slab(15, 60), 0.4, 0.0, "qmodel", {}, 3, 21),
}


#: Packages whose releases can change the digests (their floating-point results).
PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "highspy", "clarabel", "cvxpy")


def environment():
    """The versions of :data:`PACKAGES`, of Python (major.minor) and the machine type."""
    env = {p: version(p) for p in PACKAGES}
    env["python"] = ".".join(platform.python_version_tuple()[:2])
    env["machine"] = platform.machine()
    return env


#: Effort fields that measure time, not work: they differ from run to run.
TIMING_FIELDS = {"solve_time", "lp_seconds", "seconds", "cpu_seconds", "wall_time", "cpu_time"}


def run_case(name):
    """The networks of case ``name`` (see :data:`CASES`)."""
    geometry, mu, bias, sampler, options, count, seed = CASES[name]
    problem = gl.Problem.create(geometry(), mu, bias)
    cls = gl.get_sampler(sampler)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return cls(problem, **options).run(count, seed=seed)


def digest(nets):
    """sha256 over the forces and the effort records of ``nets`` (timings left out)."""
    h = hashlib.sha256()
    for a in (nets.q1, nets.q2, nets.s1, nets.s2):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    for k in sorted(nets.effort):
        if k in TIMING_FIELDS:
            continue
        h.update(k.encode())
        h.update(np.ascontiguousarray(nets.effort[k]).astype(np.float64).tobytes())
    return h.hexdigest()


if __name__ == "__main__":
    names = sys.argv[1:] or list(CASES)
    json.dump({"environment": environment(), "digests": {n: digest(run_case(n)) for n in names}}, sys.stdout,
              indent=1, sort_keys=True)
    sys.stdout.write("\n")
