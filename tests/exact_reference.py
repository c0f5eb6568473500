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
