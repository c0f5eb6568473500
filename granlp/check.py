"""The shared checker: every network that leaves a sampler goes through here.

It verifies, bead by bead, the paper's eq. (1) written in normal and tangential
components, each contact with its own angle (the geometry's ``theta1, theta2``;
60 degrees on the regular lattice), (:func:`granlp.equations.equilibrium_residuals`, not the builder's
eq. (5)) and the contact law (unilaterality, eq. 6, and the Coulomb edges with the
bias of eq. 12) on both lower contacts, relative to the forces at that bead.

Tolerance: a bead passes when every residual ``r`` satisfies
``|r| <= rtol * F_b + atol * F_max`` where ``F_b`` is the sum of the magnitudes of
all normal and tangential forces at the bead plus its weight, and ``F_max`` the
largest ``F_b`` of the network.  Defaults ``rtol = 1e-9``, ``atol = 1e-12``: a
network exact to double precision passes with a margin of about 1e5.  Beads that do
not exist must carry exactly zero force, and every value must be finite.
"""

from dataclasses import dataclass, field
import os

import numpy as np

from .equations import contact_margins, equilibrium_residuals, normal_tangential
from .errors import NetworkViolationError
from .network import Networks, iter_load, load

__all__ = ["CheckReport", "check", "verify", "check_file", "RTOL", "ATOL", "SCALAR_SAMPLERS"]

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


@dataclass
class CheckReport:
    """Result of :func:`check`.

    Attributes
    ----------
    ok : bool
        True when no bead of any network violates anything.
    n_networks : int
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


#: Samplers of the scalar q-model: their networks carry vertical charges only
#: (``s = 0``), so only vertical balance and ``q >= 0`` apply to them.
SCALAR_SAMPLERS = ("qmodel",)


def check(networks, rtol=RTOL, atol=ATOL):
    """Verify networks against equilibrium (eq. 1) and the contact law.

    Networks of a scalar model (``sampler`` in :data:`SCALAR_SAMPLERS`, the q-model of
    Liu et al.) are checked against what that model conserves: vertical balance,
    ``q1, q2 >= 0`` and ``s1 = s2 = 0``.

    Parameters
    ----------
    networks : Networks or str or os.PathLike
        Networks in memory, or the path of a ``.npz`` file (read with
        :func:`granlp.load`, which raises :class:`~granlp.NetworkFileError` on an
        unreadable file).
    rtol, atol : float
        Tolerances (see the module docstring).

    Returns
    -------
    CheckReport
    """
    if isinstance(networks, (str, os.PathLike)):
        return _check_path(networks, rtol, atol)
    if not isinstance(networks, Networks):
        raise TypeError("check() takes Networks or a file path")
    g = networks.geometry
    mask = g.mask
    lims = networks.law.limits()
    q1, q2, s1, s2 = networks.q1, networks.q2, networks.s1, networks.s2
    with np.errstate(all="ignore"):
        angles = g.contact_trig()  # (sin, cos) of each bead's four contact angles
        n1, t1, n2, t2 = normal_tangential(q1, q2, s1, s2, angles[2], angles[3])
        N1, T1, N2, T2 = normal_tangential(*networks.incoming(), angles[0], angles[1])
        w = g.weight
        res = list(equilibrium_residuals(n1, t1, n2, t2, N1, T1, N2, T2, w, angles))
        res = [np.abs(r) for r in res]
        for n, t, (lo, hi) in ((n1, t1, lims[0]), (n2, t2, lims[1])):
            res.extend(np.maximum(-m, 0.0) for m in contact_margins(n, t, lo, hi))
        scale = sum(np.abs(a) for a in (n1, t1, n2, t2, N1, T1, N2, T2)) + w
        fmax = np.nanmax(np.where(mask, scale, 0.0), axis=(-2, -1), keepdims=True)
        allowed = rtol * scale + atol * fmax
        stack = np.stack(res)  # (condition, n, depth, width)
        finite = np.isfinite(np.stack([q1, q2, s1, s2])).all(axis=0)
        bad = (stack > allowed) | ~finite
        bad &= mask
        # beads that do not exist must carry nothing
        ghost = (~mask) & ((q1 != 0) | (q2 != 0) | (s1 != 0) | (s2 != 0))
        rel = np.where(mask, stack / np.where(scale > 0, scale, 1.0), 0.0)
        rel = np.where(finite & mask, rel, np.where(mask, np.inf, 0.0))
    if networks.sampler in SCALAR_SAMPLERS:
        # vertical balance of the charges, q >= 0, no horizontal forces
        C_in = networks.incoming()[0] + networks.incoming()[1]
        scale_s = np.abs(C_in) + np.abs(q1 + q2) + w
        r_s = np.stack([np.abs(q1 + q2 - C_in - w), np.maximum(-q1, 0), np.maximum(-q2, 0), np.abs(s1), np.abs(s2)])
        fmax_s = np.max(np.where(mask, scale_s, 0.0), axis=(-2, -1), keepdims=True)
        bad = ((r_s > rtol * scale_s + atol * fmax_s) | ~finite) & mask
        rel = np.where(mask, r_s / np.where(scale_s > 0, scale_s, 1.0), 0.0)
        names = ("vertical balance", "q1 >= 0", "q2 >= 0", "s1 = 0 (scalar model)", "s2 = 0 (scalar model)")
    else:
        names = _NAMES
    per_net = bad.any(axis=(0, 2, 3)) | ghost.any(axis=(1, 2))
    n_viol = int(bad.sum() + ghost.sum())
    maxres = {name: float(np.max(rel[c])) if rel[c].size else 0.0 for c, name in enumerate(names)}
    worst = None
    if n_viol:
        if bad.any():
            score = np.where(bad, rel, -1.0)
            c, k, z, i = np.unravel_index(np.argmax(score), score.shape)
            worst = (int(k), int(z), int(i), names[c], float(rel[c, k, z, i]))
        else:
            k, z, i = np.argwhere(ghost)[0]
            worst = (int(k), int(z), int(i), "force on a bead that does not exist", float("inf"))
    return CheckReport(
        ok=n_viol == 0,
        n_networks=len(networks),
        n_bad_networks=int(per_net.sum()),
        n_violations=n_viol,
        max_residual=maxres,
        worst=worst,
        bad_networks=np.flatnonzero(per_net),
        rtol=rtol,
        atol=atol,
    )


def verify(networks, rtol=RTOL, atol=ATOL):
    """Like :func:`check` but raise :class:`NetworkViolationError` on any violation.

    Returns the :class:`CheckReport` when every network passes.
    """
    report = check(networks, rtol=rtol, atol=atol)
    if not report.ok:
        raise NetworkViolationError(str(report), report)
    return report


def check_file(path, rtol=RTOL, atol=ATOL):
    """Check a ``.npz`` network file; see :func:`check`."""
    return check(os.fspath(path), rtol=rtol, atol=atol)


def _check_path(path, rtol, atol):
    """Check a file batch by batch (:func:`granlp.network.iter_load`): memory stays
    bounded whatever the number of networks; the report is that of the whole file."""
    parts = []
    for start, nets in iter_load(path):
        rep = check(nets, rtol=rtol, atol=atol)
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
