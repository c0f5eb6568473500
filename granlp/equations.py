"""The vertex equations: the one place where the physics of a bead is written.

Conventions (docs/file-format.md).  Contact angle ``theta = 60 deg``, ``t = tan(theta)`` on the
regular lattice; with geometric disorder (``docs/disorder.md``) every contact has its
own angle, and the per-bead functions below take the angles of the bead's four
contacts (the regular lattice is the case where all four are ``pi/3``: every formula
then reduces bit for bit to its 60 degree form).  For
each bead the unknowns are the forces it exerts on its two lower contacts:
``q1, q2`` vertical components (positive downward) on the lower-right (1) and
lower-left (2) contacts, ``s1, s2`` horizontal components (positive towards +x).
Upper-case ``Q1, S1`` (``Q2, S2``) are what the bead receives from its upper-left
(upper-right) neighbour.  Forces are in units of the bead weight.

Everything else in granlp (the sequential builder, the LP, the checker, the
samplers) takes its equations from here:

- :data:`EQUILIBRIUM_OWN`, :data:`EQUILIBRIUM_IN`, :data:`EQUILIBRIUM_RHS`: the three
  lines of the paper's eq. (4) as a coefficient table (used by the LP);
- :func:`vertex_charges`, :func:`vertex_split`: the same equations solved for the
  free parameter ``p = s1 - s2`` (eq. 5, used by the builders);
- :func:`cone_slopes`, :func:`p_interval`: the contact law (eqs. 6-8, 12) in the
  ``(q, s)`` variables and as an interval for ``p``;
- :func:`normal_tangential`, :func:`equilibrium_residuals`: eq. (1) in normal and
  tangential components (used by the independent checker);
- :func:`stress`: the stress tensor of eq. (15).

The scalar kernels are compiled with numba and also callable from plain Python
(``.py_func``).
"""

import math

import numba
import numpy as np

__all__ = [
    "THETA",
    "SIN",
    "COS",
    "TAN",
    "g",
    "cone_slopes",
    "contact_slopes",
    "check_friction",
    "equilibrium_tables",
    "vertex_coefficients",
    "N_VCOEF",
    "vertex_base",
    "p_interval_k",
    "interval_coefficients",
    "N_ICOEF",
    "p_interval_lin",
    "p_interval_bounds",
    "EQUILIBRIUM_OWN",
    "EQUILIBRIUM_IN",
    "EQUILIBRIUM_RHS",
    "vertex_charges",
    "vertex_split",
    "p_interval",
    "normal_tangential",
    "equilibrium_residuals",
    "contact_margins",
    "stress",
    "contact_stress",
]

#: Contact angle to the horizontal, radians (60 degrees).
THETA = math.pi / 3.0
SIN = math.sin(THETA)
COS = math.cos(THETA)
#: ``t = tan(theta) = sqrt(3)``.
TAN = math.tan(THETA)


def g(m, t=TAN):
    """``g(m) = (1 + m t) / (t - m)``, increasing in ``m`` for ``m < t``.

    A contact-1 force with ``t1 = m n1`` has ``s1 = g(m) q1``; a contact-2 force with
    ``t2 = m n2`` has ``s2 = -g(-m) q2`` (docs/file-format.md, "Contact laws").  ``t`` is the
    tangent of that contact's angle (``sqrt 3`` on the regular lattice); works
    elementwise on arrays.
    """
    return (1.0 + m * t) / (t - m)


def cone_slopes(law, theta1=THETA, theta2=THETA):
    """The contact law as two cones in the ``(q, s)`` plane.

    Parameters
    ----------
    law : granlp.ContactLaw
    theta1, theta2 : float, optional
        Angles (radians, to the horizontal) of the lower-right (1) and lower-left (2)
        contact; default 60 degrees.

    Returns
    -------
    numpy.ndarray, shape (4,)
        ``(a1, b1, a2, b2)`` such that the law (eqs. 6-8, 12) reads
        ``a1 q1 <= s1 <= b1 q1`` and ``a2 q2 <= s2 <= b2 q2``, together with
        ``q1, q2 >= 0``.  ``a < b`` strictly when ``mu > 0``, and then the cone
        implies ``q >= 0`` and ``n >= 0``; at ``mu = 0`` the cone is a ray and
        ``q >= 0`` must be imposed separately.
    """
    return contact_slopes(law, np.float64(theta1), np.float64(theta2))


def contact_slopes(law, theta1, theta2):
    """Per-contact cone slopes: :func:`cone_slopes` for arrays of angles.

    Parameters
    ----------
    law : granlp.ContactLaw
    theta1, theta2 : array_like
        Angles (radians) of each bead's lower-right and lower-left contact.

    Returns
    -------
    numpy.ndarray, shape ``theta1.shape + (4,)``
        ``(a1, b1, a2, b2)`` of every bead; ``g`` uses ``t = tan(theta)`` of the
        contact it describes.  Where an angle is exactly ``pi/3`` the value is
        exactly the regular lattice's (``tan`` is taken from :data:`TAN`).
    """
    th1 = np.asarray(theta1, dtype=float)
    th2 = np.asarray(theta2, dtype=float)
    t1 = np.where(th1 == THETA, TAN, np.tan(th1))
    t2 = np.where(th2 == THETA, TAN, np.tan(th2))
    (lo1, hi1), (lo2, hi2) = law.limits()
    return np.stack([g(lo1, t1), g(hi1, t1), -g(-lo2, t2), -g(-hi2, t2)], axis=-1)


def check_friction(mu, theta_min):
    """Refuse a friction coefficient the contact law cannot take on some contact.

    The law ``mu_lo n <= t <= mu_hi n`` is a bounded cone only for
    ``mu < tan(theta)`` on every contact (paper section 2, per contact).

    Raises
    ------
    InvalidParameterError
        If ``mu >= tan(theta_min)``.
    """
    from .errors import InvalidParameterError

    lim = math.tan(theta_min)
    if not mu < lim:
        raise InvalidParameterError(
            f"mu = {mu} is not below tan(theta) = {lim:.6f} of the flattest contact "
            f"(smallest contact angle {math.degrees(theta_min):.4f} deg): the tangential force "
            "would be unbounded there; lower mu or the disorder")


# ---------------------------------------------------------------------------
# Equilibrium of one bead, eq. (4), as a coefficient table.
# Columns of EQUILIBRIUM_OWN: the bead's own (q1, q2, s1, s2);
# columns of EQUILIBRIUM_IN: what it receives, (Q1, Q2, S1, S2);
# row r reads  OWN[r] . (q1,q2,s1,s2) + IN[r] . (Q1,Q2,S1,S2) = RHS[r] * w.
#   row 0: s1 + s2 = S1 + S2                           (horizontal charge, eq. 3)
#   row 1: q1 + q2 = Q1 + Q2 + w                       (vertical charge, eq. 2)
#   row 2: the torque T1 + T2 + t1 + t2 = 0 times -2/(cos1 + cos2); at 60 deg
#          q1 - q2 - t (s1 + s2) = Q2 - Q1 + t (S1 + S2)
# (equilibrium_tables gives the rows for any contact angles; the constants below
# are its 60 degree case.)
# ---------------------------------------------------------------------------


def equilibrium_tables(theta_u1, theta_u2, theta1, theta2):
    """The three lines of eq. (4) for beads with per-contact angles.

    Parameters
    ----------
    theta_u1, theta_u2, theta1, theta2 : array_like (broadcast together)
        Angles (radians, to the horizontal) of the bead's upper-left, upper-right,
        lower-right and lower-left contacts.

    Returns
    -------
    own, inc : numpy.ndarray, shape ``(..., 3, 4)``
        Row ``r`` reads ``own[r] . (q1, q2, s1, s2) + inc[r] . (Q1, Q2, S1, S2) =
        EQUILIBRIUM_RHS[r] * w``.  Rows 0 and 1 (horizontal and vertical balance)
        do not depend on the angles.  Row 2 is the torque balance
        ``T1 + T2 + t1 + t2 = 0`` (arm = radius for every contact) with
        ``t1 = -q1 cos1 + s1 sin1``, ``t2 = q2 cos2 + s2 sin2``,
        ``T1 = -Q1 cosU1 + S1 sinU1``, ``T2 = Q2 cosU2 + S2 sinU2``, multiplied by
        ``-2 / (cos1 + cos2)`` so that at 60 degrees it is exactly
        ``q1 - q2 - t (s1 + s2) + Q1 - Q2 - t (S1 + S2) = 0`` (bit for bit:
        ``2 cos/(cos + cos) = 1`` and ``sin/cos = tan`` in double precision).
    """
    tu1, tu2, t1, t2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (theta_u1, theta_u2, theta1, theta2)))
    cu1, su1, cu2, su2 = np.cos(tu1), np.sin(tu1), np.cos(tu2), np.sin(tu2)
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    f = -2.0 / (c1 + c2)
    shape = t1.shape + (3, 4)
    own = np.zeros(shape)
    inc = np.zeros(shape)
    own[..., 0, 2] = own[..., 0, 3] = 1.0
    inc[..., 0, 2] = inc[..., 0, 3] = -1.0
    own[..., 1, 0] = own[..., 1, 1] = 1.0
    inc[..., 1, 0] = inc[..., 1, 1] = -1.0
    # torque: -q1 c1 + q2 c2 + s1 sn1 + s2 sn2 - Q1 cU1 + Q2 cU2 + S1 snU1 + S2 snU2 = 0, times f
    own[..., 2, 0] = -c1 * f
    own[..., 2, 1] = c2 * f
    own[..., 2, 2] = s1 * f
    own[..., 2, 3] = s2 * f
    inc[..., 2, 0] = -cu1 * f
    inc[..., 2, 1] = cu2 * f
    inc[..., 2, 2] = su1 * f
    inc[..., 2, 3] = su2 * f
    return own, inc


EQUILIBRIUM_OWN, EQUILIBRIUM_IN = equilibrium_tables(THETA, THETA, THETA, THETA)
EQUILIBRIUM_RHS = np.array([0.0, 1.0, 0.0])
for _a in (EQUILIBRIUM_OWN, EQUILIBRIUM_IN, EQUILIBRIUM_RHS):
    _a.setflags(write=False)

#: Number of per-bead coefficients returned by :func:`vertex_coefficients`.
N_VCOEF = 6


def vertex_coefficients(theta_u1, theta_u2, theta1, theta2):
    """Coefficients of eq. (5) for a bead with per-contact angles.

    Solving the torque line for ``q1`` with ``q2 = C - q1``, ``C = Q1 + Q2 + w``,
    ``s1 = (Sigma + p)/2``, ``s2 = (Sigma - p)/2`` gives
    ``q1 (c1 + c2) = c2 C + T1 + T2 + sn1 s1 + sn2 s2`` (``c, sn``: cosine and sine
    of the contact angle), i.e.

    ``q1 = Q2 + w/2 + X``, ``q2 = Q1 + w/2 - X`` with
    ``X = tau Sigma + eS (S1 - S2) + eQ1 Q1 + eQ2 Q2 + eW w + kappa p``,

    - ``tau = (snU1 + snU2 + sn1 + sn2) / (2 (c1 + c2))`` (``= tan 60`` exactly on
      the regular lattice),
    - ``kappa = (sn1 - sn2) / (2 (c1 + c2))``: how ``q1`` moves with ``p`` (zero
      when ``sn1 = sn2``),
    - ``eS = (snU1 - snU2) / (2 (c1 + c2))``, ``eQ1 = (c2 - cU1)/(c1 + c2)``,
      ``eQ2 = (cU2 - c1)/(c1 + c2)``, ``eW = (c2 - c1) / (2 (c1 + c2))``: all exactly
      zero on the regular lattice, where this is the paper's eq. (5).

    Parameters
    ----------
    theta_u1, theta_u2, theta1, theta2 : array_like
        Angles (radians) of the upper-left, upper-right, lower-right, lower-left
        contacts (the top layer's lid and a missing neighbour: any angle, e.g. pi/3;
        they carry either no force or a symmetric vertical load, whose torque is 0).

    Returns
    -------
    numpy.ndarray, shape ``(..., 6)``
        ``(tau, kappa, eS, eQ1, eQ2, eW)``.
    """
    tu1, tu2, t1, t2 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (theta_u1, theta_u2, theta1, theta2)))
    cu1, su1, cu2, su2 = np.cos(tu1), np.sin(tu1), np.cos(tu2), np.sin(tu2)
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    den = c1 + c2
    tau = ((su1 + su2) + (s1 + s2)) / (2.0 * den)
    kappa = (s1 - s2) / (2.0 * den)
    eS = (su1 - su2) / (2.0 * den)
    eQ1 = (c2 - cu1) / den
    eQ2 = (cu2 - c1) / den
    eW = (c2 - c1) / (2.0 * den)
    return np.stack([tau, kappa, eS, eQ1, eQ2, eW], axis=-1)


@numba.njit(cache=True, inline="always")
def vertex_base(Q1, Q2, S1, S2, w, tau, eS, eQ1, eQ2, eW):
    """``q1, q2`` of eq. (5) at ``p = 0`` for per-contact angles (:func:`vertex_coefficients`).

    The bead's forces are then ``q1 = v1 + kappa p``, ``q2 = v2 - kappa p``.  With
    the regular lattice's coefficients (``tau = tan 60``, the rest 0) this is
    :func:`vertex_charges` bit for bit.
    """
    X = tau * (S1 + S2) + (eS * (S1 - S2) + eQ1 * Q1 + eQ2 * Q2 + eW * w)
    return Q2 + 0.5 * w + X, Q1 + 0.5 * w - X


@numba.njit(cache=True, inline="always")
def _ge(alpha, beta, lo, hi):
    # alpha p >= beta
    if alpha > 0.0:
        v = beta / alpha
        if v > lo:
            lo = v
    elif alpha < 0.0:
        v = beta / alpha
        if v < hi:
            hi = v
    elif beta > 0.0:
        return math.inf, -math.inf
    return lo, hi


@numba.njit(cache=True, inline="always")
def p_interval_k(v1, v2, kappa, Sigma, a1, b1, a2, b2):
    """Interval of ``p`` when ``q1 = v1 + kappa p``, ``q2 = v2 - kappa p`` (per-contact angles).

    Parameters
    ----------
    v1, v2 : float
        ``q1, q2`` at ``p = 0`` (:func:`vertex_base`).
    kappa : float
        ``dq1/dp`` (:func:`vertex_coefficients`).
    Sigma : float
        Horizontal charge received, ``S1 + S2``.
    a1, b1, a2, b2 : float
        Cone slopes of the bead's two lower contacts (:func:`contact_slopes`).

    Returns
    -------
    lo, hi : float
        Every condition is linear in ``p``: ``q1, q2 >= 0``,
        ``(1 - 2 a1 kappa) p >= 2 a1 v1 - Sigma``, ``(1 - 2 b1 kappa) p <= 2 b1 v1 - Sigma``,
        ``(1 - 2 a2 kappa) p <= Sigma - 2 a2 v2``, ``(1 - 2 b2 kappa) p >= Sigma - 2 b2 v2``,
        so the allowed set is the interval ``[lo, hi]`` (empty when ``lo > hi``,
        ``(inf, -inf)`` when a condition cannot hold).  At ``kappa = 0`` it is
        :func:`p_interval` bit for bit.
    """
    lo = -math.inf
    hi = math.inf
    if kappa == 0.0:
        if v1 < 0.0 or v2 < 0.0:
            return math.inf, -math.inf
    else:
        lo, hi = _ge(kappa, -v1, lo, hi)
        lo, hi = _ge(-kappa, -v2, lo, hi)
    lo, hi = _ge(1.0 - 2.0 * a1 * kappa, 2.0 * a1 * v1 - Sigma, lo, hi)
    lo, hi = _ge(2.0 * b1 * kappa - 1.0, Sigma - 2.0 * b1 * v1, lo, hi)
    lo, hi = _ge(2.0 * a2 * kappa - 1.0, 2.0 * a2 * v2 - Sigma, lo, hi)
    lo, hi = _ge(1.0 - 2.0 * b2 * kappa, Sigma - 2.0 * b2 * v2, lo, hi)
    return lo, hi


@numba.njit(cache=True, inline="always")
def vertex_charges(Q1, Q2, Sigma, w):
    """Vertical forces passed down, eq. (5): fixed by what the bead receives.

    ``q1 = Q2 + w/2 + t Sigma``, ``q2 = Q1 + w/2 - t Sigma`` with
    ``Sigma = S1 + S2``.
    """
    return Q2 + 0.5 * w + TAN * Sigma, Q1 + 0.5 * w - TAN * Sigma


@numba.njit(cache=True, inline="always")
def vertex_split(Sigma, p):
    """Horizontal forces passed down, eq. (5): ``s1 = (Sigma+p)/2``, ``s2 = (Sigma-p)/2``."""
    return 0.5 * (Sigma + p), 0.5 * (Sigma - p)


@numba.njit(cache=True, inline="always")
def p_interval(q1, q2, Sigma, a1, b1, a2, b2):
    """Interval of the free parameter ``p`` allowed by the contact law.

    Parameters
    ----------
    q1, q2 : float
        The bead's vertical forces from :func:`vertex_charges`.
    Sigma : float
        Horizontal charge received, ``S1 + S2``.
    a1, b1, a2, b2 : float
        Cone slopes from :func:`cone_slopes`.

    Returns
    -------
    lo, hi : float
        ``p`` must satisfy ``lo <= p <= hi`` (eqs. 6-8 and 12); the interval is empty
        when ``lo > hi``.  A negative ``q1`` or ``q2`` (an open contact cannot pull)
        returns an empty interval ``(inf, -inf)``.
    """
    if q1 < 0.0 or q2 < 0.0:
        return math.inf, -math.inf
    # contact 1: a1 q1 <= (Sigma + p)/2 <= b1 q1
    lo = 2.0 * a1 * q1 - Sigma
    hi = 2.0 * b1 * q1 - Sigma
    # contact 2: a2 q2 <= (Sigma - p)/2 <= b2 q2
    lo2 = Sigma - 2.0 * b2 * q2
    hi2 = Sigma - 2.0 * a2 * q2
    if lo2 > lo:
        lo = lo2
    if hi2 < hi:
        hi = hi2
    return lo, hi

#: Number of per-bead coefficients returned by :func:`interval_coefficients`.
N_ICOEF = 14


def interval_coefficients(slopes, vcoef):
    """Per-bead coefficients of eq. (5) and of the ``p`` interval, for :func:`p_interval_lin`.

    :func:`p_interval_k` divides each condition ``alpha p >= beta`` by ``alpha``,
    which depends only on the bead (its cone slopes and ``kappa``): this
    precomputes the bounds as ``A v + B Sigma`` so that the builder's inner loop has
    no division on the regular lattice.  When every ``alpha > 0`` (always, unless
    ``mu`` is close to ``tan theta``) the two lower bounds come from the edges
    ``a1`` and ``b2``, the two upper bounds from ``b1`` and ``a2``:

    ``p >= (2 a1 v1 - Sigma)/alpha_a1``, ``p >= (Sigma - 2 b2 v2)/alpha_b2``,
    ``p <= (2 b1 v1 - Sigma)/alpha_b1``, ``p <= (Sigma - 2 a2 v2)/alpha_a2``,
    ``alpha_x = 1 - 2 x kappa``.  At ``kappa = 0`` (``alpha = 1``) the products are
    exactly those of :func:`p_interval`.

    Parameters
    ----------
    slopes : numpy.ndarray, shape (..., 4)
        ``(a1, b1, a2, b2)`` (``Problem.bead_slopes``).
    vcoef : numpy.ndarray, shape (..., 6)
        :func:`vertex_coefficients`.

    Returns
    -------
    numpy.ndarray, shape (..., 14)
        ``vcoef`` (6 columns), then ``A, B`` of the two lower and the two upper
        bounds (``A1, B1, A4, B4, A2, B2, A3, B3``).  Column 6 is NaN where some
        ``alpha <= 0``: there :func:`p_interval_k` must be used.
    """
    s = np.asarray(slopes, dtype=float)
    v = np.asarray(vcoef, dtype=float)
    a1, b1, a2, b2 = (s[..., j] for j in range(4))
    k = v[..., 1]
    al = [1.0 - 2.0 * x * k for x in (a1, b1, a2, b2)]
    ok = np.all([x > 0 for x in al], axis=0)
    safe = [np.where(ok, x, 1.0) for x in al]
    cols = [
        np.where(ok, (2.0 * a1) / safe[0], np.nan), -1.0 / safe[0],  # lower: contact 1, edge a1
        -(2.0 * b2) / safe[3], 1.0 / safe[3],                        # lower: contact 2, edge b2
        (2.0 * b1) / safe[1], -1.0 / safe[1],                        # upper: contact 1, edge b1
        -(2.0 * a2) / safe[2], 1.0 / safe[2],                        # upper: contact 2, edge a2
    ]
    return np.ascontiguousarray(np.concatenate([v, np.stack(cols, axis=-1)], axis=-1))


@numba.njit(cache=True, inline="always")
def p_interval_bounds(v1, v2, kappa, Sigma, A1, B1, A4, B4, A2, B2, A3, B3):
    """The three lower and three upper bounds of ``p`` whose max and min are :func:`p_interval_lin`.

    ``l0, h0`` come from ``q1 = v1 + kappa p >= 0`` and ``q2 = v2 - kappa p >= 0``
    (``-inf, +inf`` at ``kappa = 0``, where these conditions do not involve ``p``:
    then ``v1, v2 >= 0`` is required separately); ``l1, l2, h1, h2`` are the cone
    edges ``a1, b2, b1, a2`` (:func:`interval_coefficients`).

    Returns
    -------
    l0, l1, l2, h0, h1, h2 : float
    """
    if kappa == 0.0:
        l0 = -math.inf
        h0 = math.inf
    else:
        x = -v1 / kappa
        y = v2 / kappa
        if kappa > 0.0:
            l0 = x
            h0 = y
        else:
            l0 = y
            h0 = x
    return (l0, A1 * v1 + B1 * Sigma, A4 * v2 + B4 * Sigma,
            h0, A2 * v1 + B2 * Sigma, A3 * v2 + B3 * Sigma)


@numba.njit(cache=True, inline="always")
def p_interval_lin(v1, v2, kappa, Sigma, A1, B1, A4, B4, A2, B2, A3, B3):
    """:func:`p_interval_k` with the bead's bounds precomputed (:func:`interval_coefficients`).

    Valid only where ``A1`` is not NaN.  Same result as :func:`p_interval_k` up to
    rounding, and bit for bit at ``kappa = 0``.  The bounds are those of
    :func:`p_interval_bounds`.
    """
    if kappa == 0.0 and (v1 < 0.0 or v2 < 0.0):
        return math.inf, -math.inf
    l0, l1, l2, h0, h1, h2 = p_interval_bounds(v1, v2, kappa, Sigma, A1, B1, A4, B4, A2, B2, A3, B3)
    lo = l0
    hi = h0
    if l1 > lo:
        lo = l1
    if h1 < hi:
        hi = h1
    if l2 > lo:
        lo = l2
    if h2 < hi:
        hi = h2
    return lo, hi


def _sincos(theta):
    if theta is None:
        return SIN, COS
    if isinstance(theta, tuple):
        return theta  # (sin, cos) precomputed, e.g. Geometry.contact_trig()
    theta = np.asarray(theta, dtype=float)
    return np.sin(theta), np.cos(theta)


def normal_tangential(q1, q2, s1, s2, theta1=None, theta2=None):
    """Normal and tangential components of the two lower contacts (docs/file-format.md).

    ``n1 = q1 sin1 + s1 cos1``, ``t1 = -q1 cos1 + s1 sin1`` (contact 1, lower-right);
    ``n2 = q2 sin2 - s2 cos2``, ``t2 = q2 cos2 + s2 sin2`` (contact 2, lower-left),
    with the sine and cosine of each contact's own angle (60 degrees when
    ``theta1``/``theta2`` are None).  Compression is positive.  Applied to
    ``(Q1, Q2, S1, S2)`` with the upper contacts' angles it gives the paper's
    upper-case ``N, T``.  Works elementwise on arrays.

    Parameters
    ----------
    q1, q2, s1, s2 : array_like
    theta1, theta2 : array_like, tuple or None
        Angles (radians) of the two contacts, broadcast against the forces, or
        their ``(sin, cos)`` pairs (:meth:`granlp.Geometry.contact_trig`).

    Returns
    -------
    n1, t1, n2, t2
    """
    sn1, c1 = _sincos(theta1)
    sn2, c2 = _sincos(theta2)
    return (
        q1 * sn1 + s1 * c1,
        -q1 * c1 + s1 * sn1,
        q2 * sn2 - s2 * c2,
        q2 * c2 + s2 * sn2,
    )


def equilibrium_residuals(n1, t1, n2, t2, N1, T1, N2, T2, w, angles=None):
    """Residuals of the three lines of the paper's eq. (1), in ``n, t`` components.

    This is the checker's form, written independently of eqs. (4)-(5): each
    contact's force is rebuilt from its ``n, t`` with its own angle
    (``q1 = n1 sin1 - t1 cos1``, ``s1 = n1 cos1 + t1 sin1``, ``q2 = n2 sin2 + t2 cos2``,
    ``s2 = -n2 cos2 + t2 sin2``, likewise ``Q, S`` from ``N, T``), then

    - vertical:   ``q1 + q2 - Q1 - Q2 - w``
    - horizontal: ``s1 + s2 - S1 - S2``
    - torque:     ``T1 + T2 + t1 + t2`` (torque arm = radius for every contact).

    At 60 degrees (``angles=None``) the first two read
    ``(-N1 - N2 + n1 + n2) sin + (T1 - T2 - t1 + t2) cos - w`` and
    ``(-N1 + N2 + n1 - n2) cos + (-T1 - T2 + t1 + t2) sin`` (the paper's eq. 1).

    Parameters
    ----------
    angles : tuple of four, optional
        ``(theta_u1, theta_u2, theta1, theta2)``: angles (radians) of the upper-left,
        upper-right, lower-right and lower-left contacts, each an array or its
        ``(sin, cos)`` pair.

    Returns
    -------
    tuple of three arrays, each zero for a bead in equilibrium.
    """
    if angles is None:
        r_v = (-N1 - N2 + n1 + n2) * SIN + (T1 - T2 - t1 + t2) * COS - w
        r_h = (-N1 + N2 + n1 - n2) * COS + (-T1 - T2 + t1 + t2) * SIN
    else:
        (su1, cu1), (su2, cu2), (sn1, c1), (sn2, c2) = (_sincos(a) for a in angles)
        r_v = (n1 * sn1 - t1 * c1 + n2 * sn2 + t2 * c2) - (N1 * su1 - T1 * cu1 + N2 * su2 + T2 * cu2) - w
        r_h = (n1 * c1 + t1 * sn1 - n2 * c2 + t2 * sn2) - (N1 * cu1 + T1 * su1 - N2 * cu2 + T2 * su2)
    r_m = T1 + T2 + t1 + t2
    return r_v, r_h, r_m


def contact_margins(n, t, mu_lo, mu_hi):
    """Margins of the contact law on one contact: all three are >= 0 when it holds.

    Returns ``(n, t - mu_lo n, mu_hi n - t)``: unilaterality (eq. 6) and the two
    Coulomb edges (eqs. 7-8, 12).
    """
    return n, t - mu_lo * n, mu_hi * n - t


def stress(N1, T1, N2, T2):
    """Stress tensor of a bead, eq. (15), from the forces it receives.

    Written for the regular lattice (60 degree contacts); with per-contact angles
    (geometric disorder) it is left as is and is only the 60 degree estimate.

    Returns
    -------
    sxx, szz, sxz : arrays
        ``sxx = (N1+N2)/4 - sqrt(3)/4 (T1-T2)``, ``szz = 3/4 (N1+N2) + sqrt(3)/4 (T1-T2)``,
        ``sxz = sxz = sqrt(3)/4 (N1-N2)`` (units of bead weight per bead area as in
        the paper; compression positive).
    """
    r3 = math.sqrt(3.0) / 4.0
    return (
        0.25 * (N1 + N2) - r3 * (T1 - T2),
        0.75 * (N1 + N2) + r3 * (T1 - T2),
        r3 * (N1 - N2),
    )


def contact_stress(Q1, Q2, S1, S2, theta_u1=None, theta_u2=None):
    """Contact (Love-Weber) stress of a bead from the two forces it receives.

    ``s_ij = -sum_c r_i F_j`` over the two upper contacts, with ``r`` the unit vector
    from the bead's centre to the contact and ``F`` the force the upper bead exerts,
    in axes ``x`` to the right and ``z`` downward (the paper's), compression positive;
    the shear is the symmetric part::

        sxx = S1 cos1 - S2 cos2
        szz = Q1 sin1 + Q2 sin2
        sxz = (Q1 cos1 - Q2 cos2 + S1 sin1 + S2 sin2) / 2

    with ``(Q1, S1)`` from the upper-left neighbour (its contact at angle ``theta_u1``
    to the horizontal) and ``(Q2, S2)`` from the upper-right one (docs/file-format.md).  It needs
    no tangential sign convention and takes per-contact angles (geometric disorder).

    Relation to eq. (15) (:func:`stress`), measured and tested
    (``tests/test_observables.py``): without friction the two are equal; with
    friction, eq. (15) evaluated with docs/file-format.md's tangential components equals this
    stress with ``T1, T2`` replaced by ``-T1, -T2``, and its ``sxz`` lacks the term
    ``(T1 + T2)/4`` (at 60 degrees).

    Parameters
    ----------
    Q1, Q2, S1, S2 : array_like
        Received vertical (downward positive) and horizontal (+x) components.
    theta_u1, theta_u2 : array_like, tuple or None
        Angles (radians) of the upper-left and upper-right contacts, or their
        ``(sin, cos)`` pairs; None means 60 degrees.

    Returns
    -------
    sxx, szz, sxz : arrays
        Units of the bead weight (per unit bead diameter), as eq. (15).
    """
    sn1, c1 = _sincos(theta_u1)
    sn2, c2 = _sincos(theta_u2)
    return (
        S1 * c1 - S2 * c2,
        Q1 * sn1 + Q2 * sn2,
        0.5 * (Q1 * c1 - Q2 * c2 + S1 * sn1 + S2 * sn2),
    )
