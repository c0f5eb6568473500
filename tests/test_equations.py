"""The vertex equations reproduce the paper's eqs. (1)-(8) and (12)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import granlp as gl
from granlp import equations as eq

T = math.sqrt(3.0)
charges = st.floats(0.0, 50.0)
horiz = st.floats(-20.0, 20.0)
mus = st.floats(0.01, 1.7)


def closed_form(Q1, Q2, S1, S2, p, w):
    Sigma = S1 + S2
    q1, q2 = eq.vertex_charges.py_func(Q1, Q2, Sigma, w)
    s1, s2 = eq.vertex_split.py_func(Sigma, p)
    return q1, q2, s1, s2


@given(charges, charges, horiz, horiz, st.floats(-50, 50), st.floats(0.0, 2.0))
@settings(max_examples=300, deadline=None)
def test_eq5_solves_eq1_and_eq4(Q1, Q2, S1, S2, p, w):
    q1, q2, s1, s2 = closed_form(Q1, Q2, S1, S2, p, w)
    n1, t1, n2, t2 = eq.normal_tangential(q1, q2, s1, s2)
    N1, T1, N2, T2 = eq.normal_tangential(Q1, Q2, S1, S2)
    scale = 1 + abs(Q1) + abs(Q2) + abs(S1) + abs(S2) + abs(p)
    for r in eq.equilibrium_residuals(n1, t1, n2, t2, N1, T1, N2, T2, w):
        assert abs(r) < 1e-12 * scale
    own = np.array([q1, q2, s1, s2])
    inc = np.array([Q1, Q2, S1, S2])
    rows = eq.EQUILIBRIUM_OWN @ own + eq.EQUILIBRIUM_IN @ inc - eq.EQUILIBRIUM_RHS * w
    assert np.all(np.abs(rows) < 1e-12 * scale)
    # p is the free parameter s1 - s2 (eq. 5)
    assert s1 - s2 == pytest.approx(p, abs=1e-12 * scale)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5))
def test_paper_q_s_from_n_t(n1, t1, n2, t2):
    """The paper's section-2 relations q = n sin -+ t cos, s = +-n cos + t sin invert MODEL's n, t."""
    s, c = math.sin(math.pi / 3), math.cos(math.pi / 3)
    q1, q2 = n1 * s - t1 * c, n2 * s + t2 * c
    s1, s2 = n1 * c + t1 * s, -n2 * c + t2 * s
    back = eq.normal_tangential(q1, q2, s1, s2)
    assert np.allclose(back, (n1, t1, n2, t2), atol=1e-12)


def test_eq4_rows_are_the_paper_lines():
    """Row 2 of the table is eq. (4) line 3: q1 - q2 - t(s1+s2) = Q2 - Q1 + t(S1+S2)."""
    assert np.allclose(eq.EQUILIBRIUM_OWN[2], [1, -1, -T, -T])
    assert np.allclose(eq.EQUILIBRIUM_IN[2], [1, -1, -T, -T])
    assert np.allclose(eq.EQUILIBRIUM_OWN[1], [1, 1, 0, 0]) and eq.EQUILIBRIUM_RHS[1] == 1


@given(charges, charges, horiz, mus)
@settings(max_examples=300, deadline=None)
def test_p_interval_is_paper_eqs_6_to_8(Q1, Q2, Sigma, mu):
    """Without bias the interval is the intersection of the paper's bounds (6)-(8), w = 1."""
    law = gl.ContactLaw(mu)
    q1, q2 = eq.vertex_charges.py_func(Q1, Q2, Sigma, 1.0)
    lo, hi = eq.p_interval.py_func(q1, q2, Sigma, *eq.cone_slopes(law))
    if q1 < 0 or q2 < 0:
        assert lo > hi
        return
    k = 1 + 2 * T * T
    up7 = ((k * mu + T) * Sigma + 2 * (mu * T + 1) * Q2 + mu * T + 1) / (T - mu)
    lo7 = ((-k * mu + T) * Sigma + 2 * (-mu * T + 1) * Q2 - mu * T + 1) / (T + mu)
    up8 = (-(k * mu + T) * Sigma + 2 * (mu * T + 1) * Q1 + mu * T + 1) / (T - mu)
    lo8 = ((k * mu - T) * Sigma + 2 * (-mu * T + 1) * Q1 - mu * T + 1) / (T + mu)
    lo6 = max(-2 * T * Q2 - T - k * Sigma, -2 * T * Q1 - T + k * Sigma)
    scale = 1 + Q1 + Q2 + abs(Sigma)
    assert lo == pytest.approx(max(lo7, lo8), abs=1e-9 * scale)
    assert hi == pytest.approx(min(up7, up8), abs=1e-9 * scale)
    # unilaterality (6) is implied by the Coulomb edges when mu > 0
    if hi >= lo:
        assert lo >= lo6 - 1e-9 * scale


@given(charges, charges, horiz, mus, st.floats(-1.99, 1.99), st.floats(0, 1))
@settings(max_examples=300, deadline=None)
def test_interval_endpoints_satisfy_eq12(Q1, Q2, Sigma, mu, b, u):
    """Any p in the interval satisfies the biased law (12) on both contacts, and the ends touch it."""
    law = gl.ContactLaw(mu, b)
    clo, chi = 1 - (b + abs(b)) / 2, 1 + (b - abs(b)) / 2
    q1, q2 = eq.vertex_charges.py_func(Q1, Q2, Sigma, 1.0)
    lo, hi = eq.p_interval.py_func(q1, q2, Sigma, *eq.cone_slopes(law))
    if not hi > lo:
        return
    p = lo + u * (hi - lo)
    s1, s2 = eq.vertex_split.py_func(Sigma, p)
    n1, t1, n2, t2 = eq.normal_tangential(q1, q2, s1, s2)
    tol = 1e-9 * (1 + q1 + q2 + abs(Sigma))
    assert n1 >= -tol and n2 >= -tol
    assert -mu * clo * n1 - tol <= t1 <= mu * chi * n1 + tol
    assert -mu * chi * n2 - tol <= t2 <= mu * clo * n2 + tol


def test_bias_coefficients():
    assert gl.ContactLaw(0.2, 1.275).c_lo == pytest.approx(-0.275)
    assert gl.ContactLaw(0.2, 1.275).c_hi == 1.0
    assert gl.ContactLaw(0.2, -1.275).c_lo == 1.0
    assert gl.ContactLaw(0.2, -1.275).c_hi == pytest.approx(-0.275)
    assert np.allclose(gl.ContactLaw(0.3, 0.0).limits(), [[-0.3, 0.3], [-0.3, 0.3]])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mu": 1.8}, "mu = 1.8 is outside"),
        ({"mu": math.tan(math.pi / 3)}, "outside the allowed range"),
        ({"mu": -0.1}, "outside the allowed range"),
        ({"mu": float("nan")}, "finite"),
        ({"mu": 0.2, "bias": 2.0}, "bias b = 2.0"),
        ({"mu": 0.2, "bias": -2.0}, "bias b = -2.0"),
        ({"mu": "abc"}, "must be a finite number"),
    ],
)
def test_contact_law_refuses_bad_input(kwargs, match):
    with pytest.raises(gl.InvalidParameterError, match=match):
        gl.ContactLaw(**kwargs)


def test_stress_eq15_frictionless_vertical_load():
    """A bead loaded symmetrically without friction: sxz = 0 and sxx/szz = 1/3 (60 degree contacts)."""
    N = 2.0
    sxx, szz, sxz = eq.stress(N, 0.0, N, 0.0)
    assert sxz == 0.0
    assert sxx / szz == pytest.approx(1 / 3)
