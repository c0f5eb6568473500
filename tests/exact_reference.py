"""The whole-network interval of one draw of the exact sampler, for its tests.

Computed by Clarabel over the whole remaining network (:class:`granlp.LinearProgram`),
not by the window models the sampler itself uses: an independent reference.
"""

import numpy as np

import granlp as gl


def whole_interval(pb, sampler, net, start, direction, t):
    """``(lo, hi)``: the values of draw ``t`` with a completion of the whole network.

    Parameters
    ----------
    pb : granlp.Problem
        The piling and contact law.
    sampler : granlp.samplers.exact.ExactSampler
        The sampler that drew ``net`` (its visiting order).
    net : granlp.Networks
        One network; its draws before ``t`` are the prefix held fixed.
    start, direction : array_like
        The visiting order of the network (:meth:`ExactSampler.visiting_order`).
    t : int
        Index of the draw along the visiting order.

    Returns
    -------
    tuple of float
        The interval of ``p`` of draw ``t`` (units of the bead weight).
    """
    orders, cum = sampler._orders(start, direction)
    z = int(np.searchsorted(cum, t, side="right") - 1)
    fixed = np.zeros(pb.shape, dtype=bool)
    fixed[:z] = True
    fixed[z, orders[z][: t - cum[z]]] = True
    lp = gl.LinearProgram(pb, backend="clarabel")
    lp.fix_beads(fixed, (net.q1[0], net.q2[0], net.s1[0], net.s2[0]))
    return lp.bead_range(z, orders[z][t - cum[z]], "p")


def final_repairs(sampler):
    """The last network's repairs whose prefix is the final network's (no later rejection before them)."""
    rej = sampler.last_rejections
    out = []
    for r in sampler.last_repairs:
        j = rej.index(tuple(r[:4]))
        if all(later[0] >= r[0] for later in rej[j + 1:]):
            out.append(r)
    return out


def check_repairs(pb, sampler, net, start, direction, repairs):
    """Assert each repair against the whole-network interval ``I`` of its draw; returns how many.

    The rejected value lies outside ``I`` (far beyond LP round-off), the interval it
    is redrawn from contains ``I``, and the value finally kept lies inside ``I``.
    """
    for t, z, i, x, lo, hi in repairs:
        L, U = whole_interval(pb, sampler, net, start, direction, t)
        width = U - L
        assert width > 0
        assert x < L - 1e-6 * width or x > U + 1e-6 * width, (x, L, U)
        assert lo <= L + 1e-7 * width and U - 1e-7 * width <= hi, (lo, hi, L, U)
        p = net.s1[0][z, i] - net.s2[0][z, i]
        assert L - 1e-7 * width <= p <= U + 1e-7 * width
    return len(repairs)


def compiled_and_python_loops(pb, count, seed):
    """Draw ``count`` networks with the compiled drawing loop and with the Python loop;
    assert the same forces and effort records (and some repairs); returns both samplers."""
    from granlp.samplers.exact import ExactSampler

    fast = ExactSampler(pb)
    slow = ExactSampler(pb)
    slow._repair_loop_start = lambda arrays, per: None
    a = fast.run(count, seed=seed)
    b = slow.run(count, seed=seed)
    assert int(np.sum(a.effort["repairs"])) >= 2
    for key in ("q1", "q2", "s1", "s2"):
        assert np.array_equal(np.asarray(getattr(a, key)), np.asarray(getattr(b, key)))
    for key in a.effort:
        if key != "lp_seconds":
            assert np.array_equal(a.effort[key], b.effort[key]), key
    return fast, slow


def assert_seed_alone(pb, kids):
    """Networks drawn in turn by one sampler equal the same seeds drawn alone (with repairs met)."""
    from granlp.samplers.exact import ExactSampler

    one = ExactSampler(pb)
    in_turn = [one.draw(k) for k in kids]
    assert sum(int(n.effort["repairs"][0]) for n in in_turn) > 0, "no repair: the test would prove nothing"
    for k, net in zip(kids[1:], in_turn[1:]):
        alone = ExactSampler(pb).draw(k)
        for f in ("q1", "q2", "s1", "s2"):
            assert np.array_equal(getattr(net, f), getattr(alone, f)), f


def fix_near_ends(sampler, a, beads, arrays, rng, power):
    """Fix the ``beads`` of layer ``a`` in ``arrays`` at ``p`` drawn near an end of their own
    boxes (``u ** power`` of the box from a random end), their forces by the bead equations."""
    from granlp.equations import vertex_split

    q1, q2, s1, s2, p = arrays[:5]
    for i in beads:
        Sigma, v1, v2, kap, lo, hi = sampler._own_box(a, i, arrays)
        u = rng.random() ** power
        pv = lo + (hi - lo) * (u if rng.random() < 0.5 else 1.0 - u)
        x1, x2 = vertex_split.py_func(Sigma, pv)
        q1[a, i], q2[a, i], s1[a, i], s2[a, i], p[a, i] = v1, v2, x1, x2, pv


def highs_window_of(sampler, a, order, k, arrays):
    """The two-layer HiGHS window of layer ``a`` with the first ``k`` beads of ``order`` fixed,
    its span ``(ka, k0, k1)``, fixed mask and the fixed beads' forces, shape (n, 4)."""
    from granlp.lp.backends.highs import HighsWindow

    win = HighsWindow(sampler._form, 2)
    win.load(a, arrays[:4], order[:k])
    ka, k0, k1 = win._span(a)
    fixed = win._state[5][ka:k1].copy()
    F = sampler._form
    vals = np.stack([np.asarray(x)[F.bead_z[ka:k1], F.bead_i[ka:k1]] for x in arrays[:4]], axis=1)
    return win, (ka, k0, k1), fixed, vals
