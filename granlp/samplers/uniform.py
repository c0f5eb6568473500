"""Uniform (flat-measure) sampling of the polytope of exact networks: hit-and-run in ``p``.

The exact networks of a problem form a polytope whose natural coordinates are the
free parameters ``p`` of the beads (docs/file-format.md: one ``p`` per bead, every force an
affine function of all ``p``).  The flat measure on it (the force-network-ensemble
measure of Snoeijer, Tighe and van Eerd) is uniform in ``p`` (any affine image of it,
e.g. in ``(q, s)`` on the polytope's affine hull, is uniform too).  This sampler runs
independent Markov chains whose stationary law is that measure:

Coordinates: sheared ``u`` (``compensation``)
---------------------------------------------
In the plain ``p`` coordinates a move of one bead's ``p`` changes the forces in its
whole downstream cone without decaying (forces are transmitted, not screened), so
the chord is limited by the tightest of hundreds of downstream contact laws and the
chains crawl.  granlp therefore moves in sheared coordinates ``u`` defined by

    dp = du + lambda dC     at every bead,

where ``dC`` is the change of the charge the bead receives (fixed by the beads
above, eq. 5): a move ``du`` of one bead also moves each bead below it by
``lambda dC``, computed in the same layer pass.  ``p = T u`` with ``T`` unit
lower-triangular (a bead's ``C`` depends only on the beads above), so ``det T = 1``
and uniform in ``u`` is exactly uniform in ``p``.  Linear response (measured while
writing this, ``scripts/bench_uniform.py`` module notes): with ``lambda = 0`` the
charge perturbation of a unit move stays of order 3 down to depth 100; with
``lambda = 1/(2 t)`` (default, ``t = tan 60``) it decays like ``1 / depth``;
``lambda = 1/t`` (the frictionless value ``p = C/t``) is marginal and larger values
diverge exponentially.  On a 15 x 50 slab at ``mu = 0.4`` this multiplied the ESS
per second of the charges by about 10 (also for hopsy's sampler given the same
coordinates).  ``compensation=0`` gives plain ``p``.

Fitted coordinates (``coordinates``)
------------------------------------
Any shift ``p - u`` that depends only on the rows above keeps ``T`` unit
lower-triangular, so the flat measure stays exact whatever the shift.  With the table
engine the default (``coordinates="auto"``) is the shift fitted by
:mod:`granlp.samplers._shear`: the least-squares prediction of ``p`` from everything
the row above passes down (a translation-invariant kernel on ``(q1, q2, s1, s2)`` of
the row above, fitted once per problem on a fixed-seed pilot chain; a piling deeper
than 48 rows is fitted again on a pilot of up to 250 rows run in the first fit's
coordinates, which fits the deep rows' law).  ``u`` is then
the part of ``p`` the state above does not predict; the response to a move decays
within tens of rows, and the slow modes of the charge shear (the row mean of ``p``,
the lowest lateral modes of the charge field) relax over tens of sweeps instead of
hundreds (docs/uniform.md, "Fitted coordinates").  ``coordinates="charge"`` keeps the
charge shear above (the earlier chains); the cone engine always uses it.

Geometric disorder (per-contact angles)
---------------------------------------
With per-contact angles (``slab(..., disorder=d)``, ``docs/disorder.md``) a bead's
vertical forces depend on its own ``p``: ``q1 = v1 + kappa p``, ``q2 = v2 - kappa p``
(:func:`granlp.equations.vertex_coefficients`), with ``v1, v2`` affine in what it
receives, and every cone has its own slopes (``Problem.bead_slopes``).  The sampler
handles this with the same moves and the same coordinates; why it stays exactly
uniform:

1. The map ``p -> (q, s)`` is still affine (each bead's forces are affine in its
   ``p`` and in what it receives), so the networks form a convex polytope ``P`` in
   ``p`` and the flat measure is uniform on it.
2. The shear is still volume-preserving.  The charge a bead *receives*,
   ``C = Q1 + Q2``, depends only on the ``p`` of beads strictly above it: a bead's own
   ``p`` changes how it splits its charge (``q1 - q2``, through ``kappa``) and its
   horizontal forces, but not what it passes down in total (``q1 + q2 = C + w``: the
   ``kappa`` terms cancel).  Hence ``p_b = u_b + lambda C_b(p above b)`` is, in layer
   order, an affine map with a unit lower-triangular matrix: ``det T = 1``, and
   uniform in ``u`` on ``T^-1 P`` is uniform in ``p`` on ``P``.  A move of ``u_b``
   still changes the forces only in ``b``'s downstream cone (the ``kappa`` change of
   its own ``q`` goes to its two lower neighbours, which are in the cone).
3. Each step is an exact Gibbs update of the uniform law along a line.  The line is
   ``p + t T e_b`` (coordinate moves; ``b`` picked uniformly, independently of the
   state) or ``p + t T (scale * xi)`` (full moves, ``xi ~ N(0, 1)``, a law symmetric
   under ``xi -> -xi``).  Every contact law at every bead is affine in ``t``,
   ``g0 + t g1 >= 0``, with ``g1`` from the same layer recursion applied to the
   direction (:mod:`granlp.samplers._hitrun`), so the allowed ``t`` are exactly the
   interval ``[tmin, tmax]`` (a constraint is skipped only when
   ``g0 >= |g1| max(-tmin, tmax)``, i.e. when it cannot shorten the chord), and
   ``t`` is drawn uniformly on it (or reflected, "Moves" below).  The transition density on the line is
   ``1 / (tmax - tmin)``, symmetric in the two end points, so each move is
   reversible with respect to the uniform law on ``P``, and so is any
   state-independent mixture of moves (``mixed``, ``overrelax``).  On a full-dimensional bounded
   convex polytope coordinate and full hit-and-run are irreducible and aperiodic
   (Smith 1984), so the chains converge to that law.

No part of this used ``kappa = 0`` or equal slopes: the regular lattice is the
special case, and there the chains are bit for bit those of the code before
disorder was supported (``tests/test_uniform_disorder.py`` compares with stored
runs).  The kernels are written once; the bead's physics is read through three
accessors (:mod:`granlp.samplers._hitrun`) that numba compiles either with the
regular lattice's constants (eq. 5 with ``t = tan 60``, one set of slopes: the
speed of the regular case is unchanged) or with the per-bead coefficient array
(about 20 % slower per step; on a regular lattice it too reproduces the stored
chains bit for bit).

The shear ``lambda = 1/(2 tan 60)`` is kept: measured on a 201 x 120 slab at
``mu = 0.4`` (``python scripts/bench_uniform.py --response --disorder d``), the
largest ``|dC|`` at depth 100 after a unit move is 0.023, 0.023, 0.024, 0.025 for
``d = 0, 1, 3, 5`` degrees (and 3.2, 3.0, 2.6, 2.2 for ``lambda = 0``): the response
still decays like ``1 / depth``, the disorder hardly changes it.

Moves
-----
``direction="coordinate"`` (default)
    Coordinate hit-and-run in ``u``: pick a bead uniformly, move its ``u`` to a
    uniform point of the chord allowed by every contact law.  The move changes the
    forces in the bead's downstream cone only, so a step costs the size of the cone
    (at most the number of beads ``N``).
``direction="hitrun"``
    Full-direction hit-and-run: ``du = scale * xi``, ``xi ~ N(0, 1)`` on every bead,
    with ``scale`` the mean charge of the bead's layer (``scaling="layer"``): the
    chord is isotropic in the rescaled coordinates ``u / scale``, in which the
    allowed interval of every bead is of order ``mu`` at every depth (a bead's
    interval grows like its charge, i.e. linearly with depth).  ``O(N)`` per step.
    Rescaling is a linear map, so the measure stays uniform.  Much slower to mix
    than coordinate moves here (the chord of a random direction is limited by the
    tightest of all ``6 N`` constraints).
``direction="mixed"``
    At each step, a full direction with probability ``1/N``, a coordinate otherwise.

Overrelaxation (``overrelax``): with probability ``a`` a move does not draw its
point uniformly on the chord ``[tmin, tmax]`` (the current point at ``t = 0``) but
reflects the current point about the chord's midpoint, ``t = tmin + tmax``.  The
chord is a function of the line, not of the point on it, so the reflection is an
involution of the chord that preserves its length measure: it is reversible with
respect to the uniform law on the chord, hence on ``P``.  The choice between the
two is made with a state-independent coin, so the mixture is reversible too, and
the uniform move (probability ``1 - a > 0``) keeps it irreducible and aperiodic.
Reflected moves are negatively correlated with the previous position, which can
cut the random-walk behaviour along long, thin directions of ``P``; but a reflection
keeps a bead's distance from the middle of its chord, so what is even in it (the
spread of the forces, the P(f) bins) is renewed only by the uniform moves.  Measured
on slabs of 15 x 50 to 15 x 200 (docs/uniform.md) it shortened some autocorrelation
times by up to 1.4x and lengthened the slowest ones by up to 1.9x, so the default is
``a = 0``: plain hit-and-run, the chains of earlier versions bit for bit.

Engines of the coordinate moves
-------------------------------
``engine="cone"`` computes each coordinate move as described above: the response
of the whole downstream cone by the layer recursion, every contact law in it, and
the update of every force in it, so a step costs the size of the cone (``x4`` per
doubling of the depth for a sweep).  ``engine="table"`` (the default wherever it
applies, ``engine="auto"``: coordinate moves on a regular cyclic slab without holes
whose every bead carries force) gives the same moves, exact chord and uniform draw
on it, at a cost that depends on the depth only through cheap per-row bookkeeping
(:func:`granlp.samplers._hitrun.table_sweep`):

1. On such a slab the response of every contact law to a unit move of one bead's
   ``u`` does not depend on the state and depends on the bead only through
   ``(z - z0, (i - i0) mod width)``: it is tabulated once
   (:func:`granlp.samplers._hitrun.response_tables`), with ``tail[d]``, the largest
   change of any law ``d`` or more rows below a unit move.
2. The piling is swept top to bottom, row by row; in a row, as many moves as it
   has beads, each on one of its beads drawn uniformly.  Forces are not updated
   move by move.  A move's change of the law values is added at once to the
   :data:`TABLE_NEAR_ROWS` rows from its own (its near field, one contiguous slice
   of the table per row).  The moves of a block of rows change the rows below the
   current row only through the change of ``y = (q1, q2, s1, s2)`` of that row,
   which the engine keeps in the eigen-coordinates of the one-row maps of the
   lateral Fourier modes (:func:`granlp.samplers._hitrun.far_tables`): when a row
   has had its moves, the block's change is added at once to the row ``near`` rows
   below, which later moves reach through their near field.  So the rows above
   ``r + near`` are exact, and the deeper ones lack exactly the block's moves so far,
   which are logged; a bead's exact values there are summed from the log (and
   cached) only when a move needs them.  After every :data:`TABLE_BLOCK_ROWS` rows the
   network is recomputed from ``u`` from there down (``O(width x rows below)``), so
   rounding never accumulates and the log stays short.
3. A move walks down its cone keeping the chord found so far, ``T = max(-tmin,
   tmax)``.  What the block's moves can have changed a law ``d`` rows below the
   current row is bounded by the smaller of ``sum |t| x tail[d]`` and a sum over the
   eigen-directions of their coordinates' sizes times their decay ``|lam|^d``, which
   keeps the cancellation of moves of both signs and each direction's own decay.
   A bead whose smallest law value, less that bound in the rows that lack the
   block's moves, is at least ``T`` times the largest change of its laws under a unit
   move cannot shorten the chord (each of its laws has ``g0 >= |g1| T``, the skip
   test of the cone engine); a whole row is passed over in one comparison when the
   same holds for its smallest values and ``tail[z - z0]``; the walk stops where the
   suffix minimum of the rows' smallest values says so, or where every row below has
   room for its own distance (both bounds decay at least like ``rho^d``, ``rho`` the
   slowest non-conserved ``|lam|``).  So the chord is exactly the one the law-by-law
   walk of the whole cone gives (a relative margin of ``1e-9`` covers rounding), and
   which rows are passed over changes no value the chain reads.

Every move is thus an exact Gibbs step on a line of ``u``, with a bead chosen
independently of the state; the blocks' fixed order makes the sweep a composition
of such steps, which leaves the uniform law invariant (a systematic-scan
Gibbs sampler).  The chains differ from the cone engine's (other order, other
rounding) but sample the same law; the engine advances by whole sweeps (``thin``
and ``burn_in`` are rounded up to whole sweeps), its chain state keeps ``u``
(segments continue it bit for bit).  Pilings with per-contact angles, heaps, holes
or unloaded beads use the cone engine (their response is state-independent but not
translation-invariant); ``engine="table"`` there is refused.

Row moves (``row_moves``)
-------------------------
The coordinate moves leave one slow mode: the mean of ``p`` over a row, which sets the
row's horizontal stress (and so ``K``) and changes no charge. With the fitted
coordinates the bottom half's stress ratio relaxed over 30-70 sweeps where the
charges took 5-10 (docs/uniform.md, "Row moves and reflection"). So with ``row_moves="on"`` (the
default with the fitted coordinates, ``"auto"``) each block of rows of the table
engine starts with one move per row of the whole row: the same ``t`` added to the
``u`` of all its beads, drawn uniformly on the exact chord of that line
(:func:`granlp.samplers._hitrun.row_moves`). The direction does not depend on the
state, so each is an exact Gibbs step and the uniform law stays invariant. On a
regular cyclic slab every bead of a row below responds alike
(:func:`granlp.samplers._hitrun.row_tables`), so only the smallest value of each law
kind of a row can end the chord: a row costs six comparisons, and the walk stops
where the far rows cannot bound it, as for the coordinate moves. The law values are
then brought up to date row by row, exactly. ``row_moves="off"`` gives the chains
without them, bit for bit.

Each step is exact: the line is pushed through the homogeneous layer recursion
(:mod:`granlp.samplers._hitrun`), and the forces are recomputed from ``p`` every
``refresh`` steps so rounding never accumulates.  Every stored network is verified
by the shared checker (a violation raises :class:`~granlp.NetworkViolationError`).

Chains, seeds and what is stored
--------------------------------
``run(count, seed)`` runs ``chains`` chains; chain ``c`` uses child ``c`` of
``SeedSequence(seed)`` (its start from one grandchild, its moves from another), so
the same seed gives the same networks.  Each chain discards ``burn_in`` steps, then
stores one network every ``thin`` steps, ``ceil(count / chains)`` networks; the file
holds the first ``count`` of them in chain order (chain 0's, then chain 1's, ...),
with ``effort_chain`` and ``effort_step`` per network.  Successive networks of a
chain are correlated: use the diagnostics.

The sampler is a chain sampler (:class:`granlp.samplers.base.ChainSampler`):
:meth:`~granlp.samplers.base.ChainSampler.run_chains` returns the chains' stored
states and diagnostics, and continues them on request; :meth:`UniformSampler.schedule`
cuts a chain into segments only where the kernel recomputes the forces from ``p``
anyway, so a chain run in segments (progress bars, the ensemble runner) is bit for
bit the chain run in one call.

Adaptive burn-in and thinning
-----------------------------
``thin=None`` (the default; :meth:`UniformSampler.prepare`): before
storing anything, the chains run a pilot, one state stored per sweep, in rounds that
double its length, until the second half of the pilot has R-hat at most 1.05, or
within what stationary chains of its autocorrelation show by chance
(:func:`granlp.diagnostics.rhat_noise_limits`), and is
at least 20 integrated autocorrelation times ``tau`` long (``tau`` in sweeps, from
the smaller of the bulk and tail ESS of each diagnosed quantity, the largest over
the quantities).  The pilot is the burn-in; the thinning is ``ceil(tau)`` sweeps, so
that the stored networks are nearly independent (ESS close to their number).
Choosing the burn-in and thinning from the chains' own past and then holding them
fixed leaves every later step an exact move of the uniform law, so the stored part
is a Markov chain with the right stationary law started where the pilot ended.

Start
-----
``start="builder"``: each chain starts from its own network of the sequential
builder (:class:`~granlp.SequentialBuilder`, its ``p`` drawn uniformly in the bead's
interval, so it is inside the polytope with probability one), moved a fraction
``1/10`` of the way towards the frictionless network: the chains start from
different (overdispersed) points, as R-hat requires.  ``start="centre"``: every
chain starts from the frictionless network (``s1 = q1 / t``, ``s2 = -q2 / t``,
``p = C / t``: each diagonal carries its charge straight down), strictly inside the
polytope whenever ``mu > 0`` and every bead carries a charge (``w > 0``).  With
per-contact angles the frictionless network is the piling's unique ``mu = 0``
network (:func:`frictionless_p`), inside whenever all its ``q > 0``; where it would
need a pulling contact (large disorder, deep pilings) it is outside, and the
builder start then uses the builder's network unmoved.
``start="lp"``: a Chebyshev-like centre from a dense LP (:meth:`UniformSampler.lp_centre`,
small problems).  ``start="auto"`` (default): the first of builder, centre, lp that
gives a strictly interior point (recorded per chain in ``diagnostics["starts"]``).
With ``weight = 0`` only the beads below the loaded part of the lid (their
downstream cones) can carry force; the others are held at zero.  Limitation: under a
point load with ``weight = 0`` some contact laws at the edges of that cone hold as
equalities on every network (measured with the LP: e.g. a 15 x 3 slab with one
loaded top bead), the polytope has no interior in these coordinates and the sampler
refuses with :class:`~granlp.InvalidParameterError`.

Diagnostics
-----------
After a run, ``sampler.diagnostics`` (also stored in the file's ``info``) gives,
from the stored networks arranged as ``(chains, networks per chain)``, the
rank-normalised split R-hat, bulk and mean ESS and the Monte Carlo error
(:mod:`granlp.diagnostics`) of the charge ``C`` at chosen beads and of the
fraction of beads of the bottom half whose ``f = C / <C(z)>`` falls in each bin of
``f_bins`` (the P(f) histogram), and of the stress ratio of the bottom half,
``K(bottom half) = sum sxx / sum szz`` over its beads (eq. 15; the horizontal stress,
the slowest quantity of chains without row moves), with wall time, steps per second and the smallest
ESS per second (seconds of CPU time of the chains, compilation excluded; wall
time is recorded too) and the sweeps (``n_beads`` steps) of stored chain per
effective sample.  A :class:`ConvergenceWarning` is issued when the largest R-hat
exceeds ``rhat_warn`` (1.01).
"""

import copy
import math
import time

import numpy as np

from ..diagnostics import ConvergenceWarning, chain_verdict, rhat_noise_limits, summarize
from ..equations import N_VCOEF, TAN, vertex_coefficients
from ..errors import BuilderStalledError, InvalidParameterError
from ..network import cascade
from ..options import Option
from . import _hitrun as H
from ._shear import FIT_MIN_ROWS, circulant, decays, fit_kernel
from .base import ChainSampler

__all__ = ["UniformSampler", "ConvergenceWarning", "frictionless_p", "halfspaces", "free_parameters",
           "DIRECTIONS", "STARTS", "ENGINES", "COORDINATES", "ROW_MOVES", "DEFAULT_F_BINS", "DEFAULT_COMPENSATION",
           "TABLE_BLOCK_ROWS", "TABLE_NEAR_ROWS", "DEFAULT_OVERRELAX", "FITTED_OVERRELAX",
           "PILOT_RHAT", "PILOT_TAUS", "PILOT_ALARM", "MAX_PILOT_SWEEPS", "pilot_test",
           "pilot_round"]

#: Starting-point strategies (module docstring, "Start").
STARTS = ("auto", "builder", "centre", "lp")
#: Move types and their kernel codes (module docstring, "Moves").
DIRECTIONS = {"hitrun": H.HITRUN, "coordinate": H.COORDINATE, "mixed": H.MIXED}
#: How coordinate moves are computed (module docstring, "Engines").
ENGINES = ("auto", "table", "cone")
#: Coordinates of the coordinate moves (module docstring, "Fitted coordinates").
COORDINATES = ("auto", "fitted", "charge")
#: Where the table engine applies (the refusals of the options that need it).
_TABLE_APPLIES = "coordinate moves on a regular cyclic slab without holes whose every bead carries force"
#: Values of ``row_moves`` (module docstring, "Row moves").
ROW_MOVES = ("auto", "on", "off")
#: Rows per block of the tabulated engine (:func:`granlp.samplers._hitrun.table_sweep`), by coordinates:
#: the fitted response decays within tens of rows, so the network is recomputed every 16 rows (measured
#: at 15 x 1000: 820, 266, 245 and 299 ms per sweep for 1, 8, 16 and 32 rows; with the far-field bound,
#: one sweep of an equilibrated state: 67.7 ms for 16 rows, 62-64 for 24-128 at 15 x 1000, within 5 % at
#: 15 x 200, 38 against 40-42 at 50 x 100); the charge shear's slowly decaying response keeps one row
#: (the earlier chains).
TABLE_BLOCK_ROWS = {"fitted": 16, "charge": 1}
#: Near field of the tabulated engine, in rows, by coordinates: a move's change of the law values is
#: added at once to this many rows from its own, deeper ones are logged (``near`` of
#: :func:`granlp.samplers._hitrun.table_sweep`; 0 logs every move).  Measured with the fitted
#: coordinates over the first sweeps of a chain, ms per sweep for 0, 16, 32 and 48 rows: 103, 68, 59
#: and 63 at 15 x 1000, 16.1, 10.2, 8.7 and 9.3 at 15 x 200, 91, 63, 54 and 49 at 50 x 100; after 100
#: sweeps (the chain in equilibrium, its walks longer) 132 and 87 for 0 and 32 rows at 15 x 1000.  With
#: the rows synced at the near field's edge (the far-field bound of ``table_sweep``), one sweep of such a
#: state took 72-76, 70-72 and 71-79 ms for 24, 32 and 48 rows, and 129, 110, 96, 72 and 68 ms for 0, 4,
#: 8, 16 and 32 rows (another state, the deep rows' cache in use).  The charge shear gains 10-20 % at
#: 16 rows and keeps 0 (its chains stay those of the logged moves bit for bit).
TABLE_NEAR_ROWS = {"fitted": 32, "charge": 0}
#: Default compensation ``lambda`` of the sheared coordinates ``u`` (``dp = du + lambda dC``).
DEFAULT_COMPENSATION = 0.5 / TAN
#: Default probability that a move reflects the point about its chord's midpoint (module docstring, "Moves"),
#: with the charge shear.
DEFAULT_OVERRELAX = 0.0
#: The same with the fitted coordinates, where reflection cuts the autocorrelation of the charges at mid
#: depth by 1.4-1.7x (docs/uniform.md, "Row moves and reflection").
FITTED_OVERRELAX = 0.6
#: Bin edges of ``f`` whose occupation fractions are diagnosed (P(f) histogram).
DEFAULT_F_BINS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, math.inf)


def frictionless_p(geometry):
    """``p`` of the frictionless (``mu = 0``) network of the piling.

    On the regular lattice each diagonal carries its charge straight down:
    ``q1 = Q1 + w/2``, ``q2 = Q2 + w/2``, ``s1 = q1/t``, ``s2 = -q2/t``, hence
    ``p = s1 - s2 = C / t`` with ``C = q1 + q2`` (docs/file-format.md; inside every cone), in
    closed form.  With per-contact angles (geometric disorder) the frictionless
    network is still unique but mixes the charges (``docs/disorder.md``); it is
    computed layer by layer (:func:`granlp.samplers._hitrun.frictionless_kernel`:
    every contact force normal), and deep enough it may need a pulling contact
    (some ``q < 0``): it is then not a network, and the sampler does not start from
    it.

    Returns
    -------
    numpy.ndarray, shape (depth, width)
    """
    w = geometry.weight
    if geometry.regular:
        q1, q2 = cascade(geometry, lambda z, Q1, Q2: (Q1 + 0.5 * w, Q2 + 0.5 * w))
        return (q1 + q2) / TAN
    mask = np.ascontiguousarray(geometry.mask)
    coef = np.zeros(mask.shape + (H.N_COEF,))
    coef[..., :N_VCOEF] = vertex_coefficients(*geometry.contact_angles())
    cot1 = np.ascontiguousarray(1.0 / np.tan(geometry.theta1))
    p = np.zeros(mask.shape)
    out = [np.zeros(mask.shape) for _ in range(4)]
    H.frictionless_kernel(mask, np.ascontiguousarray(geometry.upper_left), np.ascontiguousarray(geometry.upper_right),
                          np.ascontiguousarray(geometry.lid, dtype=float), float(w), coef, cot1, p, *out)
    return p


def free_parameters(networks):
    """The free parameters ``p = s1 - s2`` of networks (eq. 5), shape ``(n, depth, width)``."""
    return networks.s1 - networks.s2


def halfspaces(problem):
    """The polytope of exact networks as ``A p <= b`` in the ``p`` coordinates (dense).

    For small problems only (comparisons with general polytope samplers, tests):
    ``A`` has ``6 N`` rows (per bead, both cones and ``q >= 0``, docs/file-format.md) and ``N``
    columns, the beads in row-major order of the mask.  Built from ``N + 1`` passes of
    the layer recursion (the map ``p -> (q, s)`` is affine).

    Returns
    -------
    A : numpy.ndarray, shape (6 N, N)
    b : numpy.ndarray, shape (6 N,)
    """
    g = problem.geometry
    mask = np.ascontiguousarray(g.mask)
    ul, ur = np.ascontiguousarray(g.upper_left), np.ascontiguousarray(g.upper_right)
    lid = np.ascontiguousarray(g.lid, dtype=float)
    zeros_lid = np.zeros_like(lid)
    coef = H.bead_coefficients(problem)
    idx = np.flatnonzero(mask.ravel())
    N = idx.size

    a1, b1, a2, b2 = (problem.bead_slopes[..., j].ravel()[idx] for j in range(4))

    def rows(q1, q2, s1, s2):
        q1, q2, s1, s2 = (x.ravel()[idx] for x in (q1, q2, s1, s2))
        # each row r(x) >= 0 is a constraint of the law
        return np.stack([s1 - a1 * q1, b1 * q1 - s1, s2 - a2 * q2, b2 * q2 - s2, q1, q2], axis=1).ravel()

    out = [np.zeros(mask.shape) for _ in range(4)]
    H.forward(mask, ul, ur, lid, float(g.weight), coef, np.zeros(mask.shape), *out)
    r0 = rows(*out)
    M = np.zeros((6 * N, N))
    for k, flat in enumerate(idx):
        e = np.zeros(mask.size)
        e[flat] = 1.0
        H.forward(mask, ul, ur, zeros_lid, 0.0, coef, e.reshape(mask.shape), *out)
        M[:, k] = rows(*out)
    # r0 + M p >= 0  <=>  -M p <= r0
    return -M, r0


def _int_option(name, v, minimum):
    if v is None:
        return None
    if isinstance(v, bool) or int(v) != v or v < minimum:
        raise InvalidParameterError(f"{name} must be an integer >= {minimum}, got {v!r}")
    return int(v)


#: Largest pilot run of an adaptive burn-in, in sweeps per chain.
MAX_PILOT_SWEEPS = 4000
#: The pilot's test: R-hat of its second half at most this, or within the noise of
#: stationary chains (:func:`granlp.diagnostics.rhat_noise_limits`, at the alarm
#: probability ``PILOT_ALARM``), and that half at least ``PILOT_TAUS`` integrated
#: autocorrelation times long.
PILOT_RHAT = 1.05
PILOT_TAUS = 20
#: Probability that stationary chains fail the pilot's R-hat test, all quantities together.
PILOT_ALARM = 0.01


def pilot_round(sampler, state, sweeps):
    """Advance one chain of a pilot by ``sweeps`` sweeps: ``(state, traces of every sweep's network)``.

    The state is advanced in place and returned (a worker process returns its copy).
    """
    x = sampler.advance(state, 0, sweeps)
    nets = sampler.networks(x, np.zeros(len(x), dtype=int), np.zeros(len(x), dtype=int), verify=False)
    return state, sampler.traces(nets)


def pilot_test(traces):
    """The pilot's measures of traces ``(chains, n)``, one state per sweep: ``(tau, largest R-hat, calm)``.

    ``tau`` (sweeps) is ``chains * n / ESS`` with the smaller of the bulk and tail ESS
    of each quantity, the largest over the quantities; ``calm``: every quantity's
    R-hat is at most :data:`PILOT_RHAT` or within the noise of stationary chains
    (:func:`granlp.diagnostics.rhat_noise_limits` at :data:`PILOT_ALARM`).  Constant
    quantities are left out; with fewer than 4 states, ``(inf, inf, False)``.
    """
    q = {k: v for k, v in traces.items() if np.ptp(v) > 0}
    m, n = next(iter(traces.values())).shape
    if n < 4 or not q:
        return math.inf, math.inf, False
    summ = summarize(q)
    es = [min(v["ess_bulk"], v["ess_tail"]) if v["ess_tail"] == v["ess_tail"] else v["ess_bulk"]
          for v in summ.values()]
    es = [e for e in es if e == e and e > 0]
    rh = np.array([v["rhat"] for v in summ.values()])
    limits = np.maximum(PILOT_RHAT, list(rhat_noise_limits(q, PILOT_ALARM).values()))
    return (m * n / min(es) if es else math.inf), float(rh.max()), bool(np.all(rh <= limits))


def _account(state, steps, stuck, t0, c0):
    """Add one segment's steps, stuck steps and wall/CPU time (since ``t0``, ``c0``) to a chain state."""
    state["step"] += steps
    cost = state["cost"]
    cost["steps"] += steps
    cost["stuck_steps"] += int(stuck)
    cost["seconds"] += time.perf_counter() - t0
    cost["cpu_seconds"] += time.process_time() - c0


class UniformSampler(ChainSampler):
    """Flat-measure sampler of the network polytope (see the module docstring).

    Parameters
    ----------
    problem : Problem
    chains : int
        Number of independent chains (default 4).
    thin : int, optional
        Steps between stored networks.  Default (None): the integrated
        autocorrelation time of the diagnosed quantities, measured by a pilot run
        (module docstring, "Adaptive burn-in and thinning"), rounded up to whole
        sweeps.  The fixed schedule of earlier versions is ``thin=n_beads`` (one
        sweep) with the default burn-in.
    burn_in : int, optional
        Steps discarded at the start of each chain.  Default (None): with an
        integer ``thin``, ``100 * thin``; with the measured thin, the pilot run.
        An integer with the measured thin: the pilot, made at least that long.
    direction : {"coordinate", "hitrun", "mixed"}
        Move type (module docstring).
    scaling : {"layer", "none"}
        Rescaling of the full directions: ``"layer"`` scales each bead's component by
        the mean charge of its layer (units of bead weight); ``"none"`` is isotropic
        in ``p``.  No effect on coordinate moves.
    start : {"auto", "builder", "centre", "lp"}
        Starting points (module docstring).
    refresh : int, optional
        Recompute the forces from ``p`` every ``refresh`` steps (default
        ``10 * n_beads``).
    beads : sequence of (z, i), optional
        Beads whose charge ``C`` is diagnosed (default: the middle bead of the
        top, quarter-depth, middle and bottom layers).
    f_bins : sequence of float, optional
        Bin edges of the diagnosed P(f) (default :data:`DEFAULT_F_BINS`).
    rhat_warn : float
        Largest acceptable R-hat before a :class:`ConvergenceWarning` (1.01).
    compensation : float
        Shear ``lambda`` of the coordinates (module docstring; default
        :data:`DEFAULT_COMPENSATION` ``= 1/(2 tan 60)``, 0: plain ``p``).
    engine : {"auto", "table", "cone"}
        How coordinate moves are computed (module docstring, "Engines"): ``"table"``
        (tabulated response, far rows brought up to date only where they could
        bound the chord; regular cyclic slabs whose every bead carries force; whole
        sweeps), ``"cone"`` (the whole downstream cone at every move), ``"auto"``
        (default: ``"table"`` wherever it applies).  The engine in use is
        ``engine_used``.
    overrelax : float or None
        Probability in ``[0, 1)`` that a move puts the point at the reflection of the
        current one about the chord's midpoint instead of a uniform point of the
        chord (module docstring, "Moves"; default None: :data:`FITTED_OVERRELAX` with
        the fitted coordinates, :data:`DEFAULT_OVERRELAX` otherwise; the value in use
        is :attr:`overrelax`).  Every move kind and engine.
    row_moves : {"auto", "on", "off"}
        Whole-row moves before each block of coordinate moves (module docstring,
        "Row moves"; table engine only): ``"auto"`` (default) with the fitted
        coordinates; whether they run is :meth:`row_moves_used`.
    coordinates : {"auto", "fitted", "charge"}
        Coordinates of the coordinate moves (module docstring, "Fitted coordinates"):
        ``"fitted"`` (the shift of ``p`` fitted to what the row above passes down;
        table engine only), ``"charge"`` (the charge shear ``lambda dC`` of
        ``compensation``), ``"auto"`` (default: fitted wherever the table engine runs
        on at least 16 rows and the fitted response decays).  The coordinates in use are
        ``coordinates_used``.
    """

    name = "uniform"

    def __init__(self, problem, chains=4, thin=None, burn_in=None, direction="coordinate", scaling="layer",
                 start="auto", refresh=None, beads=None, f_bins=None, rhat_warn=1.01,
                 compensation=DEFAULT_COMPENSATION, engine="auto", overrelax=None, coordinates="auto",
                 row_moves="auto"):
        super().__init__(problem)
        self.compensation = float(compensation)
        self._overrelax = None if overrelax is None else float(overrelax)
        if direction not in DIRECTIONS:
            raise InvalidParameterError(f"direction must be one of {tuple(DIRECTIONS)}, got {direction!r}")
        if engine not in ENGINES:
            raise InvalidParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
        if coordinates not in COORDINATES:
            raise InvalidParameterError(f"coordinates must be one of {COORDINATES}, got {coordinates!r}")
        if row_moves not in ROW_MOVES:
            raise InvalidParameterError(f"row_moves must be one of {ROW_MOVES}, got {row_moves!r}")
        if scaling not in ("layer", "none"):
            raise InvalidParameterError(f"scaling must be 'layer' or 'none', got {scaling!r}")
        if start not in STARTS:
            raise InvalidParameterError(f"start must be one of {STARTS}, got {start!r}")
        n = max(problem.n_beads, 1)
        self.chains = _int_option("chains", chains, 1)
        # thin=None (the default): thinning and burn-in from the measured autocorrelation
        self._requested = {"thin": _int_option("thin", thin, 1), "burn_in": _int_option("burn_in", burn_in, 0)}
        self.adaptive = thin is None
        self.thin = n if self.adaptive else self._requested["thin"]
        self.burn_in = self._requested["burn_in"]
        if self.burn_in is None:
            self.burn_in = 0 if self.adaptive else 100 * self.thin
        self.tuned = None
        self.refresh = _int_option("refresh", refresh, 1) or 10 * n
        self.direction = direction
        self.scaling = scaling
        self.start = start
        self.rhat_warn = float(rhat_warn)
        g = problem.geometry
        D, W = g.mask.shape
        if beads is None:
            beads = []
            for z in sorted({0, D // 4, D // 2, D - 1}):
                cols = np.flatnonzero(g.mask[z])
                if cols.size:
                    beads.append((z, int(cols[cols.size // 2])))
        self.beads = [(int(z), int(i)) for z, i in beads]
        for z, i in self.beads:
            if not (0 <= z < D and 0 <= i < W and g.mask[z, i]):
                raise InvalidParameterError(f"diagnosed bead ({z}, {i}) does not exist")
        self.f_bins = tuple(float(x) for x in (DEFAULT_F_BINS if f_bins is None else f_bins))
        if len(self.f_bins) < 2 or any(b <= a for a, b in zip(self.f_bins, self.f_bins[1:])):
            raise InvalidParameterError("f_bins must be increasing bin edges")
        self._p_centre = frictionless_p(g)
        self._free = self._support()
        self._lp = None
        self._static = (np.ascontiguousarray(g.mask), np.ascontiguousarray(g.upper_left),
                        np.ascontiguousarray(g.upper_right), bool(g.cyclic),
                        np.ascontiguousarray(g.lid, dtype=float), float(g.weight),
                        H.bead_coefficients(problem))
        self.engine = engine
        table_ok = direction == "coordinate" and problem.regular and bool(g.cyclic) and bool(g.mask.all()) \
            and bool(self._free.all())
        if engine == "table" and not table_ok:
            raise InvalidParameterError(f"engine='table' needs {_TABLE_APPLIES}; use engine='cone' or 'auto'")
        #: The engine in use: "table" or "cone" (``engine="auto"``: "table" wherever it applies).
        self.engine_used = "table" if (engine == "table" or (engine == "auto" and table_ok)) else "cone"
        for name, value, asked, other in (("coordinates", coordinates, "fitted", "charge"),
                                          ("row_moves", row_moves, "on", "off")):
            if value == asked and self.engine_used != "table":
                raise InvalidParameterError(f"{name}={asked!r} needs the table engine ({_TABLE_APPLIES}); use "
                                            f"{name}={other!r} or 'auto'")
        self.row_moves = row_moves
        self.coordinates = coordinates
        #: The coordinates in use: "fitted" or "charge" (``coordinates="auto"``: "fitted" with the table
        #: engine on slabs of at least 16 rows where the fitted response decays; set when the chains
        #: first run).
        self.coordinates_used = "charge" if self.engine_used == "cone" or coordinates == "charge" else None
        self._kernel = None
        self._shear = None
        self._tables = None
        if self.engine_used == "table":
            # the tabulated engine advances by whole sweeps and recomputes the network every block
            self.thin = -(-self.thin // n) * n
            self.burn_in = -(-self.burn_in // n) * n
            self.refresh = n
        self.diagnostics = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_writeable"] = [a.flags.writeable if isinstance(a, np.ndarray) else None for a in self._static]
        return state

    def __setstate__(self, state):
        # unpickled arrays come back writable: restore the read-only flags of the
        # lattice arrays, so that a worker process reuses the kernels compiled (and
        # cached) for the original types instead of compiling a second variant
        flags = state.pop("_writeable", None) or []
        self.__dict__.update(state)
        for a, w in zip(self._static, flags):
            if w is False:
                a.flags.writeable = False

    # -- options / CLI ------------------------------------------------------------
    def options(self):
        """The sampler's options as given.

        Returns
        -------
        dict
            JSON-serialisable; ``thin`` None (and ``burn_in`` None unless given) when
            they are measured (the values are in the diagnostics' ``tuned``).
        """
        thin, burn = (None, self._requested["burn_in"]) if self.adaptive else (self.thin, self.burn_in)
        return {"chains": self.chains, "thin": thin, "burn_in": burn, "direction": self.direction,
                "compensation": self.compensation, "engine": self.engine, "overrelax": self._overrelax,
                "coordinates": self.coordinates, "row_moves": self.row_moves,
                "scaling": self.scaling, "start": self.start, "refresh": self.refresh,
                "beads": self.beads, "f_bins": list(self.f_bins)}

    OPTIONS = (
        Option("chains", int, 4, "independent chains", unit="chains", low=1),
        Option("thin", int, None, "steps between stored networks (one sweep is the number of beads)",
               unit="steps", low=1,
               none="measured: the autocorrelation time of a pilot run, in whole sweeps"),
        Option("burn_in", int, None, "steps discarded per chain (with the measured thin: the least length of the "
               "pilot run)", unit="steps", low=0, none="the pilot run; with a given --thin, 100 x thin"),
        Option("direction", str, "coordinate", "coordinate hit-and-run, full-direction hit-and-run (hitrun), "
               "or a mixture", choices=tuple(DIRECTIONS)),
        Option("scaling", str, "layer", "rescale full directions by the layer's mean charge (layer) or not (none)",
               choices=("layer", "none")),
        Option("start", str, "auto", "starting points: near sequential-builder networks, the frictionless network, "
               "an LP centre, or the first of these that is strictly inside (auto)", choices=STARTS),
        Option("compensation", float, DEFAULT_COMPENSATION, "shear lambda of the coordinates, dp = du + lambda dC "
               "(1/(2 tan 60) by default; 0: plain p)"),
        Option("engine", str, "auto", "how coordinate moves are computed: response tables with the far rows "
               "brought up to date only where they could bound the chord (table; regular cyclic slabs), the whole "
               "downstream cone at every move (cone), or table wherever it applies (auto)", choices=ENGINES),
        Option("coordinates", str, "auto", "coordinates of the coordinate moves: the shear fitted to what the row "
               "above passes down (fitted; table engine), the charge shear lambda dC (charge), or fitted wherever "
               "it applies (auto: table engine, at least 16 rows)", choices=COORDINATES),
        Option("row_moves", str, "auto", "whole-row moves before each block of coordinate moves, which mix the "
               "horizontal stress of the rows (on; table engine), none (off), or on with the fitted coordinates "
               "(auto)", choices=ROW_MOVES),
        Option("overrelax", float, None, "probability that a move reflects the point about the "
               "midpoint of its chord instead of drawing it uniformly on the chord (overrelaxation)", low=0.0,
               none=f"{FITTED_OVERRELAX:g} with the fitted coordinates, {DEFAULT_OVERRELAX:g} otherwise",
               high=1.0, high_open=True),
        Option("refresh", int, None, "steps between recomputations of the forces from p", unit="steps", low=1,
               none="10 x the number of beads", cli=False),
        Option("rhat_warn", float, 1.01, "largest R-hat without a warning", low=1.0, cli=False),
    )

    # -- machinery ------------------------------------------------------------------
    def forces(self, p):
        """Forces of the network with free parameters ``p``.

        Parameters
        ----------
        p : numpy.ndarray, shape (depth, width)

        Returns
        -------
        tuple of numpy.ndarray, each (depth, width)
            ``(q1, q2, s1, s2)``, in units of the bead weight.
        """
        mask, ul, ur, _, lid, w, coef = self._static
        out = [np.zeros(mask.shape) for _ in range(4)]
        H.forward(mask, ul, ur, lid, w, coef, np.ascontiguousarray(p, dtype=float), *out)
        return tuple(out)

    def _scale(self, free):
        g = self.problem.geometry
        if self.scaling == "layer":
            nz = np.maximum(g.mask.sum(axis=1), 1)
            s = np.broadcast_to((g.layer_load() / nz)[:, None], g.mask.shape).copy()
        else:
            s = np.ones(g.mask.shape)
        return np.where(free, s, 0.0)

    def _support(self):
        """Beads that can carry force: all with gravity; with ``w = 0`` the downstream cones of the loaded lid."""
        g = self.problem.geometry
        if g.weight > 0:
            return g.mask.copy()
        free = np.zeros(g.mask.shape, dtype=bool)
        free[0] = g.mask[0] & (g.lid > 0)
        ul, ur = g.upper_left, g.upper_right
        for z in range(1, g.depth):
            a = np.where(ul[z] >= 0, free[z - 1, np.maximum(ul[z], 0)], False)
            b = np.where(ur[z] >= 0, free[z - 1, np.maximum(ur[z], 0)], False)
            free[z] = g.mask[z] & (a | b)
        return free

    def lp_centre(self, max_beads=2000):
        """A deep interior point from a linear program (dense; ``n_beads <= max_beads``).

        Maximises ``tau`` such that every contact-law slack of every bead that can
        carry force is at least ``tau`` times the mean charge of its layer (a
        Chebyshev-like centre in relative units), with scipy's HiGHS.

        Returns
        -------
        numpy.ndarray, shape (depth, width)
            ``p`` of the centre (0 on beads that carry no force).

        Parameters
        ----------
        max_beads : int
            Largest piling for which the dense LP is attempted.
        """
        from scipy.optimize import linprog

        pr = self.problem
        g = pr.geometry
        if pr.n_beads > max_beads:
            raise InvalidParameterError(f"start='lp' builds a dense LP: at most {max_beads} beads, got {pr.n_beads}")
        A, b = halfspaces(pr)
        free = self._free
        idx = np.flatnonzero(g.mask.ravel())
        keep_b = free.ravel()[idx]
        rows = np.repeat(keep_b, 6)
        A, b = A[rows][:, keep_b], b[rows]
        scale = np.repeat(self._scale(self._free).ravel()[idx][keep_b], 6)
        n = A.shape[1]
        # A p + tau * scale <= b, maximise tau (<= 1)
        res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.c_[A, scale], b_ub=b,
                      bounds=[(None, None)] * n + [(None, 1.0)], method="highs")
        if res.status != 0 or -res.fun <= 0:
            raise InvalidParameterError(
                f"start='lp': the polytope has no interior point (largest relative slack "
                f"{-res.fun if res.status == 0 else 'n/a'}; {res.message}): some contact laws hold as equalities "
                "on every network (e.g. at the edges of the cone below a point load with weight = 0); uniform "
                "sampling of such a lower-dimensional polytope is not supported")
        p = np.zeros(g.mask.shape)
        p.ravel()[idx[keep_b]] = res.x[:n]
        return p

    def _interior(self, p):
        q = self.forces(p)
        if self.problem.law.mu == 0 or not self._free.any():
            return True
        return H.min_slack(self._free, self._static[6], *q) > 0

    def start_point(self, rng):
        """The starting ``p`` of one chain and how it was found (module docstring, "Start").

        Parameters
        ----------
        rng : numpy.random.Generator
            Draws the builder's network (``start="builder"`` or ``"auto"``).

        Returns
        -------
        p : numpy.ndarray, shape (depth, width)
        how : str
            ``"builder"``, ``"centre"`` or ``"lp"``.
        """
        tried = []
        for how in (("builder", "centre", "lp") if self.start == "auto" else (self.start,)):
            if how == "centre":
                p = self._p_centre.copy()
            elif how == "lp":
                if self._lp is None:
                    self._lp = self.lp_centre()
                p = self._lp.copy()
            else:
                from .sequential import SequentialBuilder

                try:
                    raw = SequentialBuilder(self.problem).build(rng)[4]
                except BuilderStalledError as e:
                    tried.append(f"builder: {str(e).split(';')[0]}")
                    continue
                p = 0.9 * raw + 0.1 * self._p_centre
                if not self._interior(p) and self._interior(raw):
                    # the frictionless point is outside (a disordered piling whose mu = 0
                    # network would need a pulling contact): start from the builder's own
                    # network.  On the regular lattice the centre is in the closed
                    # polytope, so this never happens when the builder's point is inside.
                    p = raw
            if self._interior(p):
                return p, how
            tried.append(f"{how}: not strictly inside the polytope")
        raise InvalidParameterError("no starting point strictly inside the polytope (" + "; ".join(tried) + ")")

    # -- the chain primitives (granlp.samplers.base.ChainSampler) -------------------
    def start_chain(self, ss):
        """A fresh chain from SeedSequence ``ss``: its start from one child, its moves from another.

        Parameters
        ----------
        ss : numpy.random.SeedSequence

        Returns
        -------
        dict
            The chain's state: ``x`` (``p``, shape (depth, width)), ``rng`` (the
            moves' Generator), ``step`` (0), ``start`` (how the start was found, see
            :meth:`start_point`) and ``cost`` (steps, seconds, cpu_seconds,
            stuck_steps, all 0).
        """
        s_start, s_moves = ss.spawn(2)
        p0, how = self.start_point(np.random.default_rng(s_start))
        return {"x": np.ascontiguousarray(p0, dtype=float), "rng": np.random.default_rng(s_moves), "step": 0,
                "start": how, "cost": {"steps": 0, "seconds": 0.0, "cpu_seconds": 0.0, "stuck_steps": 0}}

    def schedule(self, step, n_keep, pieces=1):
        """Segments from chain step ``step`` to ``n_keep`` more stored states.

        A segment ends where the one long run of the kernel would recompute the
        forces from ``p`` anyway (a multiple of ``refresh`` steps that is in the
        burn-in or a storing step), so that running the segments one after the
        other gives the same chain bit for bit as one call.  About ``pieces``
        segments of similar length when such ends exist; one segment otherwise.

        Parameters
        ----------
        step : int
            Steps the chain has done.
        n_keep : int
            States to store.
        pieces : int
            Wanted number of segments.

        Returns
        -------
        list of (int, int)
            ``(discarded steps, stored states)`` per segment.
        """
        B, th, R = self.burn_in, self.thin, self.refresh
        S = int(step)
        E = max(S, B) + int(n_keep) * th
        if pieces <= 1 or E <= S:
            return [(max(B - S, 0), int(n_keep))]
        cand = np.arange((S // R + 1) * R, min(B, E - 1) + 1, R, dtype=np.int64)
        j0 = max(S - B, 0) // th + 1
        store = B + th * np.arange(j0, j0 + int(n_keep) - 1, dtype=np.int64)
        cand = np.concatenate([cand, store[store % R == 0]])
        target = (E - S) / pieces
        ends, last = [], S
        for T in cand:
            if T - last >= target and E - T >= 0.5 * target:
                ends.append(int(T))
                last = T
        ends.append(E)
        out, T0 = [], S
        for T1 in ends:
            nb = max(0, min(B, T1) - T0) if T0 < B else 0
            nk = (T1 - max(T0, B)) // th if T1 > B else 0
            out.append((nb, nk))
            T0 = T1
        return out

    def prepare(self, states, progress=False, executor=None, saved=None, save=None):
        """Adaptive burn-in and thinning: a pilot run of the fresh chains ``states``.

        Does nothing unless ``thin`` is None (measured, the default).  The chains run in
        rounds (about 20 sweeps, then doubling the length so far), storing one
        state per sweep, until the second half of what they ran passes the test:
        each quantity's R-hat at most :data:`PILOT_RHAT` or within the noise of
        stationary chains (:func:`granlp.diagnostics.rhat_noise_limits`), and its length per
        chain at least :data:`PILOT_TAUS` integrated autocorrelation times ``tau`` (in
        sweeps, ``chains * n / ESS`` with the smaller of the bulk and tail ESS of
        each diagnosed quantity, the largest over quantities), or until
        :data:`MAX_PILOT_SWEEPS`.  The whole pilot is the burn-in (a given
        ``burn_in`` makes it at least that long), and the thinning is
        ``ceil(tau)`` sweeps.  Rounds are whole multiples of
        ``refresh`` when that is at most 100 sweeps, so that the chains' later
        segments stay exact (:meth:`schedule`).

        Parameters
        ----------
        states : list of dict
            The chains (:meth:`start_chain`), advanced in place.
        progress : bool
            Progress bar in sweeps.
        executor : concurrent.futures.Executor, optional
            Runs each chain's part of a round as one task (:func:`pilot_round`);
            the chains and the result are those of a run without it.
        saved : dict, optional
            A record that ``save`` received from an earlier call on the same chains
            (same problem, options and seeds): the pilot continues after its last
            round, or, if it had finished, is not run again.  The chains and the
            result are those of an uninterrupted call.
        save : callable, optional
            Called after every round with the pilot's record: a picklable dict of
            its own (a copy of the chains' states, the traces so far and, once the
            pilot has finished, what it measured), to be kept or written.

        Returns
        -------
        dict or None
            ``self.tuned``: ``burn_in`` and ``thin`` (steps), ``tau_sweeps``,
            ``pilot_sweeps``, ``pilot_rhat``, ``passed`` (the test), or None.
        """
        from .base import progress_bar

        if not self.adaptive:
            return None
        N = max(self.problem.n_beads, 1)
        lcm = self.refresh * N // math.gcd(self.refresh, N)
        block = lcm if lcm <= 100 * N else N
        floor = self._requested["burn_in"] or 0
        rec = {"hist": [dict() for _ in states], "total": 0, "sweeps": 0, "add": -(-20 * N // block) * block,
               "tuned": None}
        if saved is not None:
            rec = copy.deepcopy(saved)
            for st, new in zip(states, rec.pop("states")):
                st.clear()
                st.update(new)
            if rec["tuned"] is not None:
                self.tuned = dict(rec["tuned"])
                self.thin, self.burn_in = self.tuned["thin"], self.tuned["burn_in"]
                return self.tuned
        hist = rec["hist"]
        self.thin, self.burn_in = N, 0
        if executor is not None:
            self.advance(states[0], 0, 0)  # the fitted coordinates and the tables, once, before the tasks copy them
        bar = progress_bar(progress, desc=f"{self.name} chains (pilot)", unit="sweep", initial=rec["total"] / N)
        try:
            while True:
                add = rec["add"]
                if executor is None:
                    done = (pilot_round(self, st, add // N) for st in states)
                else:
                    done = [f.result() for f in [executor.submit(pilot_round, self, st, add // N) for st in states]]
                for st, h, (new, tr) in zip(states, hist, done):
                    if new is not st:
                        st.clear()
                        st.update(new)
                    for k, v in tr.items():
                        h.setdefault(k, []).append(v)
                    if bar is not None:
                        bar.update(add / N)
                rec["total"] = total = rec["total"] + add
                rec["sweeps"] = n = total // N  # kept for readers of the record, who do not know N
                half = {k: np.stack([np.concatenate(h[k])[n - n // 2:] for h in hist]) for k in hist[0]}
                tau, rh, calm = pilot_test(half)
                passed = calm and n // 2 >= PILOT_TAUS * tau and total >= floor
                if passed or n >= MAX_PILOT_SWEEPS:
                    break
                rec["add"] = max(block, min(total, MAX_PILOT_SWEEPS * N - total) // block * block)
                if save is not None:
                    save(copy.deepcopy(dict(rec, states=states)))
        finally:
            if bar is not None:
                bar.close()
        self.burn_in = max(total, floor)
        self.thin = int(math.ceil(tau)) * N if math.isfinite(tau) else N
        self.tuned = {"burn_in": self.burn_in, "thin": self.thin, "tau_sweeps": tau, "pilot_sweeps": total // N,
                      "pilot_rhat": rh, "passed": bool(passed)}
        if save is not None:
            save(copy.deepcopy(dict(rec, states=states, tuned=self.tuned)))
        return self.tuned

    def advance(self, state, n_burn, n_keep):
        """Continue a chain: ``n_burn`` discarded steps, then ``n_keep`` states every ``thin`` steps.

        Parameters
        ----------
        state : dict
            The chain's state (:meth:`start_chain`), updated in place.
        n_burn, n_keep : int

        Returns
        -------
        numpy.ndarray, shape (n_keep, depth, width)
            The stored ``p``.
        """
        self._warm()
        if self.engine_used == "table":
            return self._advance_table(state, n_burn, n_keep)
        mask, ul, ur, cyclic, lid, w, coef = self._static
        bz, bi = np.nonzero(self._free)
        bz = np.ascontiguousarray(bz, dtype=np.int64)
        bi = np.ascontiguousarray(bi, dtype=np.int64)
        if bz.size == 0:
            bz = np.zeros(1, dtype=np.int64)
            bi = np.zeros(1, dtype=np.int64)
        out = np.zeros((int(n_keep),) + mask.shape)
        p = state["x"]
        t0, c0 = time.perf_counter(), time.process_time()
        stuck = H.run_chain(mask, ul, ur, cyclic, lid, w, coef, self._scale(self._free), self.compensation, bz, bi,
                            DIRECTIONS[self.direction], state["rng"], p, int(n_burn), int(n_keep), self.thin,
                            self.refresh, out, overrelax=self.overrelax)
        _account(state, int(n_burn) + int(n_keep) * self.thin, stuck, t0, c0)
        return out

    def _advance_table(self, state, n_burn, n_keep):
        """:meth:`advance` with the tabulated engine (whole sweeps; the state keeps its ``u``)."""
        mask, ul, ur, cyclic, lid, w, _ = self._static
        coef = H.bead_coefficients(self.problem, compact=True)
        D = mask.shape[0]
        N = max(self.problem.n_beads, 1)
        shear = self.shear()
        if self._tables is None:
            bz, bi = (np.ascontiguousarray(a, dtype=np.int64) for a in np.nonzero(self._free))
            rows = np.r_[np.arange(0, D, TABLE_BLOCK_ROWS[self.coordinates_used]), D].astype(np.int64)
            first = np.searchsorted(bz, np.arange(D + 1)).astype(np.int64)
            rtab = H.row_tables(mask, ul, ur, coef, shear, self.row_moves_used())
            resp = H.response_tables(mask, ul, ur, coef, shear)
            self._tables = (resp + (rtab, H.far_tables(mask, ul, ur, coef, shear, resp[1])),
                            (rows, first, bz, bi, TABLE_NEAR_ROWS[self.coordinates_used]))
        tables, blocks = self._tables
        u = state.get("u")
        if u is None:
            u = np.zeros(mask.shape)
            H.sheared_of_p(mask, ul, ur, lid, w, coef, shear, np.ascontiguousarray(state["x"], dtype=float), u)
        nb_sweeps, thin = -(-int(n_burn) // N), self.thin // N
        out = np.zeros((int(n_keep),) + mask.shape)
        t0, c0 = time.perf_counter(), time.process_time()
        stuck, p = H.table_chain((mask, ul, ur, bool(cyclic), lid, w), coef, tables, blocks, (shear, self.overrelax),
                                 state["rng"], u, (nb_sweeps, int(n_keep), thin), out)
        state["u"] = u
        state["x"] = p
        _account(state, (nb_sweeps + int(n_keep) * thin) * N, stuck, t0, c0)
        return out

    @property
    def overrelax(self):
        """The probability of a reflected move in use (``overrelax``, or its default for the coordinates).

        Returns
        -------
        float
            The given ``overrelax``; if None, :data:`FITTED_OVERRELAX` with the fitted
            coordinates and :data:`DEFAULT_OVERRELAX` otherwise.
        """
        if self._overrelax is not None:
            return self._overrelax
        if self.engine_used == "table":
            self.shear()
        return FITTED_OVERRELAX if self.coordinates_used == "fitted" else DEFAULT_OVERRELAX

    def row_moves_used(self):
        """Whether the table engine's sweeps move whole rows too (``row_moves``; module docstring, "Row moves").

        Returns
        -------
        bool
            ``"on"``: True; ``"off"``: False; ``"auto"``: True with the fitted
            coordinates.  Known once :meth:`shear` has chosen the coordinates.
        """
        if self.engine_used != "table":
            return False
        if self.row_moves == "auto":
            self.shear()
            return self.coordinates_used == "fitted"
        return self.row_moves == "on"

    def shear(self):
        """The shear of the table engine's coordinates, ``(lam, kernel)`` (:func:`granlp.samplers._hitrun.forward_sheared`).

        With the fitted coordinates the kernel is :func:`granlp.samplers._shear.fit_kernel`
        of the problem (fitted on first use, the same for every chain and seed) and
        ``lam`` is unused; with the charge shear the kernel is empty and ``lam`` is
        ``compensation``.

        Returns
        -------
        tuple (float, numpy.ndarray (4, k, k))
        """
        if self._shear is None:
            if self.coordinates_used is None:
                # (a slab too shallow for auto is not fitted at all)
                if self.coordinates == "fitted" or self.problem.geometry.mask.shape[0] >= FIT_MIN_ROWS:
                    self._kernel = fit_kernel(self.problem)
                keep = self._kernel is not None and (self.coordinates == "fitted"
                                                     or decays(self.problem, self._kernel))
                self.coordinates_used = "fitted" if keep else "charge"
            if self.coordinates_used == "fitted":
                self._shear = (0.0, circulant(self._kernel))
            else:
                self._shear = (self.compensation, H.NO_KERNEL)
        return self._shear

    def _use_kernel(self, kernel):
        """Use the fitted coordinates of ``kernel`` (4, width) instead of :func:`granlp.samplers._shear.fit_kernel`'s.

        For the pilots of the fit itself; before the chains first run.
        """
        self._kernel = np.array(kernel, dtype=float)
        self.coordinates_used = "fitted"
        self._shear = None
        self._tables = None

    def _chain(self, c_ss, n_keep):
        """One whole chain from SeedSequence ``c_ss``: (stored p, stuck steps, wall s, CPU s, start)."""
        st = self.start_chain(c_ss)
        out = self.advance(st, self.burn_in, n_keep)
        c = st["cost"]
        return out, c["stuck_steps"], c["seconds"], c["cpu_seconds"], st["start"]

    def _warm(self):
        """Compile the kernels outside the timed region (numba cache makes it cheap).

        The kernels exist in two compiled forms (module docstring, "Geometric
        disorder"): the regular lattice's, and the per-bead one, warmed only for a
        disordered problem.
        """
        kind = "regular" if self._static[6].ndim == 1 else "general"
        warmed = UniformSampler.__dict__.get("_warmed_kinds", set())
        if kind in warmed:
            return
        UniformSampler._warmed_kinds = warmed | {kind}
        from ..geometry import slab
        from ..problem import Problem

        g = slab(2, 2) if kind == "regular" else slab(2, 2, disorder=1.0, disorder_seed=0)
        tiny = UniformSampler(Problem.create(g, 0.3), chains=1, thin=2, burn_in=0, direction="mixed",
                              start="centre", engine="cone")
        for d in DIRECTIONS:
            tiny.direction = d
            tiny._chain(np.random.SeedSequence(0), 1)
        if kind == "regular":
            UniformSampler(Problem.create(g, 0.3), chains=1, thin=4, burn_in=0, start="centre",
                           engine="table")._chain(np.random.SeedSequence(0), 1)

    # -- diagnostics ----------------------------------------------------------------
    def traces(self, nets):
        """Diagnosed quantities of each network of ``nets`` (module docstring, "Diagnostics").

        Parameters
        ----------
        nets : Networks

        Returns
        -------
        dict of str -> numpy.ndarray, shape (len(nets),)
            ``C[z,i]`` at the diagnosed beads, ``P(f in [a,b))``: the fraction of
            the bottom half's beads whose ``f`` is in each bin of ``f_bins``, and
            ``K(bottom half)``: ``sum sxx / sum szz`` over the bottom half's beads
            (eq. 15; left out where the bottom half carries no load).
        """
        out = {}
        C = nets.charge
        for z, i in self.beads:
            out[f"C[{z},{i}]"] = C[:, z, i]
        D = self.problem.shape[0]
        f = nets.f[:, D // 2:]
        ok = self.problem.geometry.mask[D // 2:]
        n = ok.sum()
        for a, b in zip(self.f_bins, self.f_bins[1:]):
            out[f"P(f in [{a:g},{b:g}))"] = (((f >= a) & (f < b)) & ok).sum(axis=(1, 2)) / n
        sxx, szz, _ = nets.stress("eq15")
        den = (szz[:, D // 2:] * ok).sum(axis=(1, 2))
        if np.all(den > 0):
            out["K(bottom half)"] = (sxx[:, D // 2:] * ok).sum(axis=(1, 2)) / den
        return out

    def diagnose(self, traces, cost, starts=None):
        """Diagnostics of stored states (module docstring, "Diagnostics").

        Parameters
        ----------
        traces : dict of str -> numpy.ndarray, shape (chains, per_chain)
            :meth:`traces` of each chain's stored networks.
        cost : dict
            ``steps``, ``seconds``, ``cpu_seconds``, ``stuck_steps`` of all chains.
        starts : list of str, optional
            How each chain started.

        Returns
        -------
        dict
            ``chains``, ``per_chain``, costs, ``quantities`` (:func:`granlp.diagnostics.summarize`),
            the verdict (:func:`granlp.diagnostics.chain_verdict`: ``max_rhat``,
            ``min_ess_bulk``, ``min_ess_tail``, ``converged``), ``min_ess_per_second``
            and ``sweeps_per_ess``; or a ``note`` with fewer than 4 states per chain.
        """
        first = next(iter(traces.values()))
        chains, per = first.shape
        cpu = cost.get("cpu_seconds", 0.0)
        steps = cost.get("steps", 0)
        d = {"chains": chains, "per_chain": per, "engine": self.engine_used, "coordinates": self.coordinates_used,
             "row_moves": self.row_moves_used(), "overrelax": self.overrelax, "steps": steps,
             "seconds": cost.get("seconds", 0.0),
             "cpu_seconds": cpu, "steps_per_second": steps / cpu if cpu > 0 else math.inf,
             "stuck_steps": cost.get("stuck_steps", 0)}
        if starts is not None:
            d["starts"] = list(starts)
        if self.tuned is not None:
            d["tuned"] = dict(self.tuned)
        if per < 4:
            d["note"] = "fewer than 4 networks per chain: no R-hat / ESS"
            return d
        summ = summarize({k: v for k, v in traces.items() if np.ptp(v) > 0})
        d["quantities"] = summ
        d.update(chain_verdict(summ, self.rhat_warn))
        es = d["min_ess_bulk"]
        d["min_ess_per_second"] = es / cpu if cpu > 0 and es == es else math.nan
        # cost of one effective sample in sweeps (n_beads steps) of the stored part of the chains
        sweeps = chains * per * self.thin / max(self.problem.n_beads, 1)
        d["sweeps_per_ess"] = sweeps / es if es == es and es > 0 else math.nan
        return d

    def run(self, count, seed=None, progress=False):
        """Run the chains and return ``count`` verified networks (module docstring).

        Parameters
        ----------
        count : int
            Networks returned; each chain stores ``ceil(count / chains)``.
        seed : int, SeedSequence, Generator or None
        progress : bool
            Progress bar in sweeps (burn-in and sampling), shown once the chains
            have run for 2 s.

        Returns
        -------
        Networks
            ``sampler="uniform"``, chain by chain; ``info`` holds the options and
            ``diagnostics`` (also in ``self.diagnostics``).

        Warns
        -----
        ConvergenceWarning
            When the largest R-hat of the diagnosed quantities exceeds ``rhat_warn``;
            its message is the one-line verdict
            (:func:`granlp.diagnostics.convergence_verdict`).
        """
        nets = super().run(count, seed=seed, progress=progress)
        self.diagnostics = nets.info["diagnostics"]
        return nets
