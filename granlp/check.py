"""The shared checker: every network that leaves a sampler goes through here.

It verifies, bead by bead, the paper's eq. (1) written in normal and tangential
components, each contact with its own angle (the geometry's ``theta1, theta2``;
60 degrees on the regular lattice), and the contact law (unilaterality, eq. 6, and
the Coulomb edges with the bias of eq. 12) on both lower contacts, relative to the
forces at that bead.  The balance is written independently of the builders'
eqs. (4)-(5): each contact's vertical and horizontal force is rebuilt from its
``n, t`` and the forces, the torques and the weight are summed
(:func:`granlp.equations.equilibrium_residuals`).

Which physics applies is the network's :attr:`~granlp.Networks.model`:
``"vector"`` networks are checked as above; ``"scalar"`` networks (the q-model of
Liu et al., ``s = 0``) against what that model conserves: vertical balance of the
charges, ``q1, q2 >= 0`` and ``s1 = s2 = 0``.

Tolerance: a bead passes when every residual ``r`` satisfies
``|r| <= rtol * F_b + atol * F_max`` where ``F_b`` is the sum of the magnitudes of
all normal and tangential forces at the bead plus its weight (scalar model: of the
charges received and passed on plus the weight), and ``F_max`` the largest ``F_b``
of the network.  Defaults ``rtol = 1e-9``, ``atol = 1e-12``: a network exact to
double precision passes with a margin of about 1e5.  Beads that do not exist must
carry exactly zero force, and every value must be finite.

Two implementations give the same verdicts and the same residuals, bit for bit: a
compiled one (numba; one pass over the beads of a network, and a second pass only
over a network where some residual exceeds ``rtol * F_b``), used by default, and the
NumPy reference, ``check(..., jit=False)``.
"""

from dataclasses import dataclass, field
import math
import os

import numba
import numpy as np

from .equations import contact_margins, equilibrium_residuals, normal_tangential
from .errors import NetworkViolationError
from .network import Networks, iter_load
from .validation import check_real

__all__ = ["CheckReport", "check", "verify", "check_file", "RTOL", "ATOL"]

#: Default relative tolerance of the checker.
RTOL = 1e-9
#: Default tolerance relative to the largest force of the network.
ATOL = 1e-12

_NAMES = (
    "vertical balance",
    "horizontal balance",
    "torque balance",
    "n1 >= 0",
    "contact 1 lower Coulomb edge",
    "contact 1 upper Coulomb edge",
    "n2 >= 0",
    "contact 2 lower Coulomb edge",
    "contact 2 upper Coulomb edge",
)
_SCALAR_NAMES = ("vertical balance", "q1 >= 0", "q2 >= 0", "s1 = 0 (scalar model)", "s2 = 0 (scalar model)")
_GHOST = "force on a bead that does not exist"


@dataclass
class CheckReport:
    """Result of :func:`check`.

    ``str(report)`` is the one-line verdict ``granlp check`` prints.

    Parameters
    ----------
    ok : bool
        True when no bead of any network violates anything.
    n_networks : int
        Networks checked.
    n_bad_networks : int
        Networks with at least one violation.
    n_violations : int
        Number of (network, bead, condition) violations.
    max_residual : dict
        For each condition, the largest relative violation ``|r| / F_b`` seen (0 for
        inequalities that hold).
    worst : tuple or None
        ``(network, z, i, condition, relative value)`` of the worst violation.
    bad_networks : numpy.ndarray of int
        Indices of the networks that fail.
    rtol, atol : float
        The tolerances the networks were checked with.
    """

    ok: bool
    n_networks: int
    n_bad_networks: int
    n_violations: int
    max_residual: dict
    worst: tuple = None
    bad_networks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    rtol: float = RTOL
    atol: float = ATOL

    def __str__(self):
        if self.ok:
            eq = max(v for k, v in self.max_residual.items() if "balance" in k)
            return (
                f"OK: {self.n_networks} network(s) pass (max relative equilibrium residual "
                f"{eq:.1e}, tolerance rtol={self.rtol:g}, atol={self.atol:g})"
            )
        k, z, i, what, val = self.worst
        return (
            f"FAIL: {self.n_bad_networks} of {self.n_networks} network(s) violate the model "
            f"({self.n_violations} violation(s)); worst: network {k}, bead (z={z}, i={i}), "
            f"{what}, relative violation {val:.3e} (tolerance rtol={self.rtol:g})"
        )


def check(networks, rtol=RTOL, atol=ATOL, jit=True):
    """Verify networks against equilibrium (eq. 1) and the contact law.

    Networks whose :attr:`~granlp.Networks.model` is ``"scalar"`` (the q-model of
    Liu et al.) are checked against what that model conserves: vertical balance,
    ``q1, q2 >= 0`` and ``s1 = s2 = 0``.

    Parameters
    ----------
    networks : Networks or str or os.PathLike
        Networks in memory, or the path of a ``.npz`` file (read batch by batch
        with :func:`granlp.network.iter_load`, which raises
        :class:`~granlp.NetworkFileError` on an unreadable file).
    rtol, atol : float
        Tolerances (see the module docstring): ``0 <= rtol < 1``, ``atol >= 0``
        (units of the bead weight), both finite.
    jit : bool, optional
        Use the compiled checker (default) or the NumPy reference; both give the
        same report.

    Returns
    -------
    CheckReport

    Raises
    ------
    InvalidParameterError
        A tolerance that is NaN, infinite or out of range (a NaN tolerance would
        pass every network).
    """
    rtol = check_real("rtol", rtol, 0.0, 1.0, high_open=True)
    atol = check_real("atol", atol, 0.0)
    if isinstance(networks, (str, os.PathLike)):
        return _check_path(networks, rtol, atol, jit)
    if not isinstance(networks, Networks):
        raise TypeError("check() takes Networks or a file path")
    core = _compiled_core if jit else _reference_core
    names, per_net, n_viol, maxres, worst = core(networks, rtol, atol)
    return CheckReport(
        ok=n_viol == 0,
        n_networks=len(networks),
        n_bad_networks=int(per_net.sum()),
        n_violations=n_viol,
        max_residual=dict(zip(names, maxres)),
        worst=worst,
        bad_networks=np.flatnonzero(per_net),
        rtol=rtol,
        atol=atol,
    )


def verify(networks, rtol=RTOL, atol=ATOL, jit=True):
    """Like :func:`check` but raise :class:`NetworkViolationError` on any violation.

    Parameters
    ----------
    networks : Networks or str or os.PathLike
        Networks in memory, or the path of a ``.npz`` file.
    rtol, atol : float
        Tolerances (see the module docstring).
    jit : bool, optional
        Use the compiled checker (default) or the NumPy reference.

    Returns
    -------
    CheckReport
        When every network passes.

    Raises
    ------
    NetworkViolationError
        Carrying the failing report.
    """
    report = check(networks, rtol=rtol, atol=atol, jit=jit)
    if not report.ok:
        raise NetworkViolationError(str(report), report)
    return report


def check_file(path, rtol=RTOL, atol=ATOL):
    """Check a ``.npz`` network file; see :func:`check`."""
    return check(os.fspath(path), rtol=rtol, atol=atol)


def _check_path(path, rtol, atol, jit):
    """Check a file batch by batch (:func:`granlp.network.iter_load`): memory stays
    bounded whatever the number of networks; the report is that of the whole file."""
    parts = []
    for start, nets in iter_load(path):
        rep = check(nets, rtol=rtol, atol=atol, jit=jit)
        parts.append((start, rep))
    if len(parts) == 1:
        return parts[0][1]
    worst = None
    for start, rep in parts:
        if rep.worst is not None and (worst is None or rep.worst[4] > worst[4]):
            worst = (rep.worst[0] + start,) + tuple(rep.worst[1:])
    reps = [rep for _, rep in parts]
    return CheckReport(
        ok=all(r.ok for r in reps),
        n_networks=sum(r.n_networks for r in reps),
        n_bad_networks=sum(r.n_bad_networks for r in reps),
        n_violations=sum(r.n_violations for r in reps),
        max_residual={k: max(r.max_residual[k] for r in reps) for k in reps[0].max_residual},
        worst=worst,
        bad_networks=np.concatenate([np.asarray(r.bad_networks, dtype=int) + s for s, r in parts]),
        rtol=rtol,
        atol=atol,
    )


# -- the NumPy reference -----------------------------------------------------
def _reference_core(networks, rtol, atol):
    """Whole-array form of the checker: ``(names, per_net, n_viol, maxres, worst)``."""
    g = networks.geometry
    mask = g.mask
    q1, q2, s1, s2 = networks.q1, networks.q2, networks.s1, networks.s2
    w = g.weight
    with np.errstate(all="ignore"):
        Q1, Q2, S1, S2 = networks.incoming()
        if networks.model == "scalar":
            # vertical balance of the charges, q >= 0, no horizontal forces
            names = _SCALAR_NAMES
            C_in = Q1 + Q2
            scale = np.abs(C_in) + np.abs(q1 + q2) + w
            stack = np.stack([np.abs(q1 + q2 - C_in - w), np.maximum(-q1, 0), np.maximum(-q2, 0), np.abs(s1), np.abs(s2)])
        else:
            names = _NAMES
            lims = networks.law.limits()
            angles = g.contact_trig()  # (sin, cos) of each bead's four contact angles
            n1, t1, n2, t2 = normal_tangential(q1, q2, s1, s2, angles[2], angles[3])
            N1, T1, N2, T2 = normal_tangential(Q1, Q2, S1, S2, angles[0], angles[1])
            res = [np.abs(r) for r in equilibrium_residuals(n1, t1, n2, t2, N1, T1, N2, T2, w, angles)]
            for n, t, (lo, hi) in ((n1, t1, lims[0]), (n2, t2, lims[1])):
                res.extend(np.maximum(-m, 0.0) for m in contact_margins(n, t, lo, hi))
            scale = sum(np.abs(a) for a in (n1, t1, n2, t2, N1, T1, N2, T2)) + w
            stack = np.stack(res)  # (condition, n, depth, width)
        fmax = np.nanmax(np.where(mask, scale, 0.0), axis=(-2, -1), keepdims=True)
        allowed = rtol * scale + atol * fmax
        finite = np.isfinite(np.stack([q1, q2, s1, s2])).all(axis=0)
        bad = ((stack > allowed) | ~finite) & mask
        # beads that do not exist must carry nothing
        ghost = (~mask) & ((q1 != 0) | (q2 != 0) | (s1 != 0) | (s2 != 0))
        rel = np.where(mask, stack / np.where(scale > 0, scale, 1.0), 0.0)
        rel = np.where(finite & mask, rel, np.where(mask, np.inf, 0.0))
    per_net = bad.any(axis=(0, 2, 3)) | ghost.any(axis=(1, 2))
    n_viol = int(bad.sum() + ghost.sum())
    maxres = [float(np.max(rel[c])) if rel[c].size else 0.0 for c in range(len(names))]
    worst = None
    if n_viol:
        if bad.any():
            score = np.where(bad, rel, -1.0)
            c, k, z, i = np.unravel_index(np.argmax(score), score.shape)
            worst = (int(k), int(z), int(i), names[c], float(rel[c, k, z, i]))
        else:
            k, z, i = np.argwhere(ghost)[0]
            worst = (int(k), int(z), int(i), _GHOST, float("inf"))
    return names, per_net, n_viol, maxres, worst


# -- the compiled checker ------------------------------------------------------
def _lattice(geometry):
    """What the kernel reads of a geometry, computed once per geometry (cached on it).

    ``trig`` (8, depth, width): sine and cosine of the upper-left, upper-right,
    lower-right and lower-left contact of every bead; on the regular lattice a
    zero-stride view of the eight 60 degree values.
    """
    got = geometry.__dict__.get("_check_lattice")
    if got is None:
        trig = geometry.contact_trig()
        flat = [a for pair in trig for a in pair]
        if geometry.regular:
            values = np.array([a.flat[0] for a in flat])
            stack = np.broadcast_to(values[:, None, None], (8,) + geometry.mask.shape)
        else:
            stack = np.stack(flat)
            stack.setflags(write=False)
        got = (geometry.mask, geometry.upper_left, geometry.upper_right, geometry.lid, stack)
        object.__setattr__(geometry, "_check_lattice", got)  # the geometry is frozen: safe to cache
    return got


def _compiled_core(networks, rtol, atol):
    """Compiled form of :func:`_reference_core` (same return value)."""
    mask, ul, ur, lid, trig = _lattice(networks.geometry)
    scalar = networks.model == "scalar"
    (lo1, hi1), (lo2, hi2) = networks.law.limits()
    params = np.array([lo1, hi1, lo2, hi2, networks.geometry.weight, rtol, atol])
    forces = (networks.q1, networks.q2, networks.s1, networks.s2)
    bad, ghost, maxres, record, value = _check_kernel(forces, (mask, ul, ur, lid, trig), params, scalar)
    names = _SCALAR_NAMES if scalar else _NAMES
    per_net = (bad + ghost) > 0
    n_bad = int(bad.sum())
    n_viol = n_bad + int(ghost.sum())
    worst = None
    if n_bad:
        c, k, z, i = (int(v) for v in record[:4])
        worst = (k, z, i, names[c], float(value[0]))
    elif n_viol:
        k, z, i = (int(v) for v in record[4:])
        worst = (k, z, i, _GHOST, float("inf"))
    return names, per_net, n_viol, [float(v) for v in maxres], worst


@numba.njit(cache=True)
def _pos(x):
    """``numpy.maximum(x, 0.0)`` (NaN propagates)."""
    return x if (x > 0.0 or x != x) else 0.0


@numba.njit(cache=True)
def _vector_residuals(f, trig, law):
    """Residuals of eq. (1) and of the contact law of one bead.

    Parameters
    ----------
    f : tuple of 8 floats
        ``q1, q2, s1, s2, Q1, Q2, S1, S2``.
    trig : tuple of 8 floats
        Sine and cosine of the upper-left, upper-right, lower-right, lower-left contact.
    law : tuple of 5 floats
        ``mu_lo1, mu_hi1, mu_lo2, mu_hi2, w``.

    Returns
    -------
    tuple of 10 floats
        The absolute balance residuals (vertical, horizontal, torque), the violations
        ``max(-margin, 0)`` of ``n >= 0`` and of the two Coulomb edges of contact 1,
        then of contact 2, and ``F_b``.  The same arithmetic, in the same order, as
        the NumPy reference.
    """
    q1, q2, s1, s2, Q1, Q2, S1, S2 = f
    su1, cu1, su2, cu2, sn1, c1, sn2, c2 = trig
    lo1, hi1, lo2, hi2, w = law
    # normal and tangential components (docs/file-format.md), compression positive
    n1 = q1 * sn1 + s1 * c1
    t1 = -q1 * c1 + s1 * sn1
    n2 = q2 * sn2 - s2 * c2
    t2 = q2 * c2 + s2 * sn2
    N1 = Q1 * su1 + S1 * cu1
    T1 = -Q1 * cu1 + S1 * su1
    N2 = Q2 * su2 - S2 * cu2
    T2 = Q2 * cu2 + S2 * su2
    # forces rebuilt from n, t; vertical and horizontal sums, torques (arm = radius)
    r_v = abs((n1 * sn1 - t1 * c1 + n2 * sn2 + t2 * c2) - (N1 * su1 - T1 * cu1 + N2 * su2 + T2 * cu2) - w)
    r_h = abs((n1 * c1 + t1 * sn1 - n2 * c2 + t2 * sn2) - (N1 * cu1 + T1 * su1 - N2 * cu2 + T2 * su2))
    r_m = abs(T1 + T2 + t1 + t2)
    scale = abs(n1) + abs(t1) + abs(n2) + abs(t2) + abs(N1) + abs(T1) + abs(N2) + abs(T2) + w
    # contact law: n >= 0, mu_lo n <= t <= mu_hi n on each lower contact
    return (r_v, r_h, r_m,
            _pos(-n1), _pos(-(t1 - lo1 * n1)), _pos(-(hi1 * n1 - t1)),
            _pos(-n2), _pos(-(t2 - lo2 * n2)), _pos(-(hi2 * n2 - t2)),
            scale)


@numba.njit(cache=True)
def _scalar_residuals(f, w):
    """Scalar-model residuals of one bead: vertical balance, ``q >= 0``, ``s = 0``.

    Same tuple layout as :func:`_vector_residuals` (the last four conditions unused).
    """
    q1, q2, s1, s2, Q1, Q2, S1, S2 = f
    C_in = Q1 + Q2
    return (abs(q1 + q2 - C_in - w), _pos(-q1), _pos(-q2), abs(s1), abs(s2),
            0.0, 0.0, 0.0, 0.0, abs(C_in) + abs(q1 + q2) + w)


@numba.njit(cache=True, error_model="numpy")
def _max_rel(m, r, sc, scf):
    """``max(m, r / sc)`` as :func:`numpy.max` takes it (a NaN wins), exactly.

    ``scf = sc (1 - 1e-7)``: the division is skipped when ``r = 0`` or
    ``r <= m scf`` (then ``r / sc < m``; in the normal range, where the product's
    rounding error is far below 1e-7), which is almost every bead.
    """
    t = m * scf
    if r == 0.0 or (r <= t and 1e-290 < t < np.inf):
        return m
    rel = r / sc
    return rel if (rel > m or rel != rel) else m


@numba.njit(cache=True)
def _max_nan(a, b):
    """``max(a, b)`` as :func:`numpy.max` takes it (a NaN wins)."""
    return b if (b > a or b != b) else a


@numba.njit(cache=True)
def _reaches(m, thr):
    """True when ``m >= thr`` or either is NaN."""
    return not m < thr


@numba.njit(cache=True)
def _fold_maxima(g, m):
    """Elementwise :func:`_max_nan` of two 9-tuples."""
    return (_max_nan(g[0], m[0]), _max_nan(g[1], m[1]), _max_nan(g[2], m[2]), _max_nan(g[3], m[3]),
            _max_nan(g[4], m[4]), _max_nan(g[5], m[5]), _max_nan(g[6], m[6]), _max_nan(g[7], m[7]),
            _max_nan(g[8], m[8]))


@numba.njit(cache=True)
def _any_reaches(m, thr):
    """True when some entry of the 9-tuple ``m`` reaches ``thr`` (:func:`_reaches`)."""
    return (_reaches(m[0], thr) | _reaches(m[1], thr) | _reaches(m[2], thr) | _reaches(m[3], thr)
            | _reaches(m[4], thr) | _reaches(m[5], thr) | _reaches(m[6], thr) | _reaches(m[7], thr)
            | _reaches(m[8], thr))


@numba.njit(cache=True)
def _before(val, c, k, z, i, bv, bc, bk, bz, bi):
    """True when violation ``(val, c, k, z, i)`` ranks before the worst so far.

    Larger relative value first; ties go to the smaller ``(condition, network, z, i)``,
    the order in which :func:`numpy.argmax` reads the reference's array.
    """
    if val != bv:
        return val > bv
    if c != bc:
        return c < bc
    if k != bk:
        return k < bk
    if z != bz:
        return z < bz
    return i < bi


@numba.njit(cache=True, error_model="numpy")
def _tally(rc, allowed, sc, c, k, z, i, best):
    """One condition of the exact sweep: ``(1, best)`` if ``rc > allowed`` else ``(0, best)``.

    ``best = (value, condition, network, z, i)`` is the worst violation so far,
    ranked as :func:`numpy.argmax` ranks the reference's array (:func:`_before`).
    """
    if not rc > allowed:
        return 0, best
    rel = rc / sc
    if _before(rel, c, k, z, i, best[0], best[1], best[2], best[3], best[4]):
        return 1, (rel, c, k, z, i)
    return 1, best


@numba.njit(cache=True, error_model="numpy")
def _tally_bead(r, allowed, sc, nc, finite, k, z, i, best):
    """The exact sweep at one bead: how many of its ``nc`` conditions fail (all of
    them where a force is not ``finite``), and the worst violation ``best`` updated
    (see :func:`_tally`); ``r`` holds the bead's nine residuals."""
    if not finite:
        if _before(np.inf, 0, k, z, i, best[0], best[1], best[2], best[3], best[4]):
            return nc, (np.inf, 0, k, z, i)
        return nc, best
    h0, best = _tally(r[0], allowed, sc, 0, k, z, i, best)
    h1, best = _tally(r[1], allowed, sc, 1, k, z, i, best)
    h2, best = _tally(r[2], allowed, sc, 2, k, z, i, best)
    h3, best = _tally(r[3], allowed, sc, 3, k, z, i, best)
    h4, best = _tally(r[4], allowed, sc, 4, k, z, i, best)
    hits = h0 + h1 + h2 + h3 + h4
    if nc == 9:
        h5, best = _tally(r[5], allowed, sc, 5, k, z, i, best)
        h6, best = _tally(r[6], allowed, sc, 6, k, z, i, best)
        h7, best = _tally(r[7], allowed, sc, 7, k, z, i, best)
        h8, best = _tally(r[8], allowed, sc, 8, k, z, i, best)
        hits += h5 + h6 + h7 + h8
    return hits, best


@numba.njit(cache=True, error_model="numpy")
def _check_kernel(forces, lattice, params, scalar):
    """Check every bead of every network; the compiled core of :func:`check`.

    One sweep over the beads of each network computes the largest relative
    residuals ``r / F_b`` and ``F_max``.  A bead whose residuals are all below
    ``rtol (1 - 1e-7) F_b`` passes whatever ``F_max`` is (when ``atol >= 0``), so the
    second, exact sweep (the full tolerance, the counts, the worst violation) runs
    only over a network where the largest relative residual reaches that, a bead
    with ``F_b = 0`` has a nonzero residual, a value is not finite, or a bead that
    does not exist carries force.

    Parameters
    ----------
    forces : tuple
        ``q1, q2, s1, s2``, float64 (n, depth, width).
    lattice : tuple
        ``mask, ul, ur, lid, trig`` (:func:`_lattice`; ``ul, ur``: -1 for no neighbour).
    params : float64 (7,)
        ``mu_lo1, mu_hi1, mu_lo2, mu_hi2, w, rtol, atol``.
    scalar : bool
        Scalar model (5 conditions) instead of the vector one (9).

    Returns
    -------
    bad, ghost : int64 (n,)
        Violations per network on existing beads, and off-mask beads carrying force.
    maxres : float64 (conditions,)
        Largest relative residual of each condition (a NaN wins, as in :func:`numpy.max`).
    record : int64 (7,), value : float64 (1,)
        ``(condition, network, z, i)`` of the worst violation, ``(network, z, i)``
        of the first off-mask bead carrying force; the worst relative value.
    """
    q1, q2, s1, s2 = forces
    mask, ul, ur, lid, trig = lattice
    n, D, W = q1.shape
    nc = 5 if scalar else 9
    law, rtol, atol = (params[0], params[1], params[2], params[3], params[4]), params[5], params[6]
    w = law[4]
    bad, ghost = np.zeros(n, np.int64), np.zeros(n, np.int64)
    first_ghost = (-1, -1, -1)
    best = (-np.inf, -1, -1, -1, -1)  # worst violation: value, condition, network, z, i
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    infs = (np.inf, np.inf, np.inf, np.inf, np.inf, np.inf, np.inf, np.inf, np.inf)
    g = zero  # largest relative residuals of each condition
    # a bead whose residuals r all satisfy r / F_b < thr passes whatever F_max is
    thr = rtol * (1.0 - 1e-7)
    for k in range(n):
        fmax = 0.0
        m = zero  # the same over network k
        recheck = not atol >= 0.0
        for exact in (False, True):
            # the exact sweep (full tolerance, counts, worst) only where the first found something
            if exact:
                recheck |= _any_reaches(m, thr)
                if not recheck:
                    break
            n_bad = n_ghost = 0
            for z in range(D):
                for i in range(W):
                    a1 = q1[k, z, i]
                    a2 = q2[k, z, i]
                    b1 = s1[k, z, i]
                    b2 = s2[k, z, i]
                    if not mask[z, i]:
                        # a bead that does not exist must carry nothing
                        if (a1 != 0.0) | (a2 != 0.0) | (b1 != 0.0) | (b2 != 0.0):
                            recheck = True
                            n_ghost += exact
                            if exact and first_ghost[0] < 0:
                                first_ghost = (k, z, i)
                        continue
                    # what the bead receives (docs/file-format.md): q1, s1 of its upper-left
                    # neighbour, q2, s2 of its upper-right; the lid gives C0/2 to each
                    # upper contact of the top layer, a missing neighbour nothing
                    u = ul[z, i]
                    v = ur[z, i]
                    zu = max(z - 1, 0)
                    uu = max(u, 0)
                    vv = max(v, 0)
                    x1 = q1[k, zu, uu]
                    y1 = s1[k, zu, uu]
                    x2 = q2[k, zu, vv]
                    y2 = s2[k, zu, vv]
                    top = 0.5 * lid[i] if z == 0 else 0.0
                    f = (a1, a2, b1, b2, x1 if u >= 0 else top, x2 if v >= 0 else top,
                         y1 if u >= 0 else 0.0, y2 if v >= 0 else 0.0)
                    angles = (trig[0, z, i], trig[1, z, i], trig[2, z, i], trig[3, z, i],
                              trig[4, z, i], trig[5, z, i], trig[6, z, i], trig[7, z, i])
                    if scalar:
                        r0, r1, r2, r3, r4, r5, r6, r7, r8, scale = _scalar_residuals(f, w)
                    else:
                        r0, r1, r2, r3, r4, r5, r6, r7, r8, scale = _vector_residuals(f, angles, law)
                    finite = math.isfinite(a1) and math.isfinite(a2) and math.isfinite(b1) and math.isfinite(b2)
                    sc = scale if scale > 0.0 else 1.0
                    if exact:
                        r = (r0, r1, r2, r3, r4, r5, r6, r7, r8)
                        hits, best = _tally_bead(r, rtol * scale + atol * fmax, sc, nc, finite, k, z, i, best)
                        n_bad += hits
                        continue
                    if scale > fmax:
                        fmax = scale
                    if finite:
                        # (a helper taking the tuples costs 40 % of the kernel: written out)
                        scf = sc * (1.0 - 1e-7)
                        m = (_max_rel(m[0], r0, sc, scf), _max_rel(m[1], r1, sc, scf), _max_rel(m[2], r2, sc, scf),
                             _max_rel(m[3], r3, sc, scf), _max_rel(m[4], r4, sc, scf), _max_rel(m[5], r5, sc, scf),
                             _max_rel(m[6], r6, sc, scf), _max_rel(m[7], r7, sc, scf), _max_rel(m[8], r8, sc, scf))
                        if not scale > 1e-250:
                            # F_b = 0 (or so small that rtol F_b may underflow): the
                            # tolerance is atol F_max alone
                            recheck |= (r0 + r1 + r2 + r3 + r4 + r5 + r6 + r7 + r8) != 0.0
                    else:
                        recheck = True
                        m = _fold_maxima(m, infs)
            bad[k] = n_bad
            ghost[k] = n_ghost
        g = _fold_maxima(g, m)
    maxres = np.array(g)
    record = np.array([best[1], best[2], best[3], best[4], first_ghost[0], first_ghost[1], first_ghost[2]], np.int64)
    return bad, ghost, maxres[:nc].copy(), record, np.array([best[0]])
