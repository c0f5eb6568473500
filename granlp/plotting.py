"""Plot helpers.  Each takes ``ax=None`` and returns the Axes; matplotlib is imported
only here (and only when a plot is made).

- :func:`plot_f_map`: grey map of ``f = C/<C(z)>`` of one network on one Axes
  (paper Fig. 3), any range of rows;
- :func:`f_map_figure`: a whole, readable figure of one network for any aspect
  ratio: a tall slab (15 x 1000) is cut into side-by-side panels of consecutive
  layers, the figure is sized to the beads, one colour bar as tall as the panels.
  ``granlp show`` draws this.
"""

import math

import numpy as np

__all__ = ["plot_f_map", "f_map_figure", "f_map_layout"]

_SIN60 = math.sqrt(3.0) / 2.0


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _rows(rows, depth):
    """``rows`` (None, (z0, z1) with None ends, or a slice) as a range of layers."""
    if rows is None:
        return 0, depth
    if isinstance(rows, slice):
        rows = (rows.start, rows.stop)
    z0, z1 = rows
    z0 = 0 if z0 is None else int(z0)
    z1 = depth if z1 is None else int(z1)
    z0, z1 = (z0 + depth if z0 < 0 else z0), (z1 + depth if z1 < 0 else z1)
    z0, z1 = max(z0, 0), min(z1, depth)
    if z1 <= z0:
        raise ValueError(f"rows {rows} select no layer of 0..{depth - 1}")
    return z0, z1


def _positions(geometry):
    """Horizontal positions of every bead: ``x = i + z/2`` (wrapped into [0, width)
    on a cyclic slab), measured from the centre of the base on a heap (Fig. 13)."""
    x = geometry.x()
    if geometry.cyclic:
        return np.mod(x, geometry.width)
    if geometry.kind == "heap":
        z_floor = geometry.depth - 1
        cols = np.flatnonzero(geometry.mask[z_floor])
        return x - x[z_floor, cols].mean()
    return x


def plot_f_map(networks, ax=None, vmax=None, cmap="Greys", colorbar=True, rows=None, index=0, title=True):
    """Grey map of the rescaled charge ``f = C/<C(z)>`` of one network (paper Fig. 3).

    Beads are drawn as discs of unit diameter at their true positions (``x = i +
    z/2``; on a heap measured from the centre of the base, as in Fig. 13), layer
    ``z = 0`` on top, depth downward; darker is a larger ``f``.

    Parameters
    ----------
    networks : Networks
        The network ``index`` of it is drawn.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on (default: a new figure).
    vmax : float, optional
        ``f`` at the dark end of the colour scale (default: the 99.5th percentile of
        the ``f`` drawn); the light end is ``f = 0``.
    cmap : str or matplotlib.colors.Colormap
        Colour map (default ``"Greys"``: white at ``f = 0``, black at ``vmax``).
    colorbar : bool
        Add a colour bar as tall as the Axes.
    rows : (int or None, int or None), optional
        Layers ``z0 <= z < z1`` drawn (default all; negative counts from the bottom).
    index : int
        Which network of ``networks`` (default the first).
    title : bool or str
        True: the sampler and contact law; a string: that title; False: none.

    Returns
    -------
    matplotlib.axes.Axes
        The Axes drawn on; its ``collections[-1]`` holds the discs.

    Examples
    --------
    >>> import granlp as gl
    >>> from granlp.plotting import plot_f_map
    >>> nets = gl.SequentialBuilder(gl.Problem.create(gl.slab(15, 60), 0.4)).run(1, seed=1)
    >>> ax = plot_f_map(nets, rows=(0, 30), vmax=2.5)       # doctest: +SKIP
    """
    ax = _axes(ax)
    g = networks.geometry
    z0, z1 = _rows(rows, g.depth)
    f = networks.f[index]
    mask = np.zeros_like(g.mask)
    mask[z0:z1] = g.mask[z0:z1]
    z, i = np.nonzero(mask)
    x = _positions(g)[z, i]
    y = z * _SIN60
    vals = f[z, i]
    if vmax is None:
        finite = vals[np.isfinite(vals)]
        vmax = float(np.percentile(finite, 99.5)) if finite.size else 1.0
    from matplotlib.collections import EllipseCollection
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    # beads as discs of unit diameter at their true positions
    discs = EllipseCollection(
        np.ones(len(x)), np.ones(len(x)), np.zeros(len(x)), units="xy",
        offsets=np.column_stack([x, y]), offset_transform=ax.transData, cmap=cmap, linewidths=0,
    )
    discs.set_array(vals)
    discs.set_clim(0, vmax)
    ax.add_collection(discs)
    ax.set_xlim(x.min() - 0.6, x.max() + 0.6)
    ax.set_ylim(y.max() + 0.6, y.min() - 0.6)  # depth downward
    ax.set_aspect("equal")
    # the vertical axis in layers z (a layer is sin 60 bead diameters high)
    ticks = MaxNLocator(nbins=8, integer=True).tick_values(z0, z1 - 1)
    ticks = ticks[(ticks >= z0) & (ticks <= z1 - 1)]
    ax.set_yticks(ticks * _SIN60)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / _SIN60:.0f}"))
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, integer=True))
    ax.set_xlabel("x from the centre (bead diameters)" if g.kind == "heap" else "x (bead diameters)")
    ax.set_ylabel("depth z (layers)")
    if title is True:
        ax.set_title(f"f = C/<C(z)>, {networks.sampler}, {_law_text(networks)}", fontsize=10)
    elif title:
        ax.set_title(str(title), fontsize=10)
    if colorbar:
        _colorbar(ax, discs)
    return ax


def _law_text(networks):
    """The contact law, or that there is none (the scalar q-model has no friction)."""
    if getattr(networks, "model", "vector") == "scalar":
        return "scalar model (no contact law)"
    return f"mu = {networks.law.mu:g}, b = {networks.law.bias:g}"


def _colorbar(ax, mappable, label="f"):
    """A colour bar exactly as tall as ``ax`` (also when ``ax`` has an equal aspect)."""
    cax = ax.inset_axes([1.03, 0.0, 0.04 if ax.bbox.width < ax.bbox.height else 0.025, 1.0])
    return ax.figure.colorbar(mappable, cax=cax, label=label)


def f_map_layout(geometry, rows=None, panels=None, max_aspect=8.0):
    """How :func:`f_map_figure` cuts a piling into panels.

    Parameters
    ----------
    geometry : Geometry
    rows : (int or None, int or None), optional
        Layers drawn (default all).
    panels : int, optional
        Number of side-by-side panels (default: the fewest whose height is at most
        ``max_aspect`` times their width, at most 12).
    max_aspect : float
        Largest height / width of one panel when ``panels`` is not given.

    Returns
    -------
    list of (int, int)
        The ``(z0, z1)`` of each panel, consecutive and covering ``rows``.
    """
    z0, z1 = _rows(rows, geometry.depth)
    n = z1 - z0
    if panels is None:
        height = n * _SIN60
        panels = max(1, min(12, math.ceil(height / (max_aspect * (geometry.width + 1)))))
    panels = max(1, min(int(panels), n))
    per = math.ceil(n / panels)
    return [(a, min(a + per, z1)) for a in range(z0, z1, per)]


def f_map_figure(networks, index=0, rows=None, panels=None, vmax=None, cmap="Greys", title=None):
    """A readable grey map of ``f`` of one network, for any aspect ratio.

    A piling much taller than wide (the 15 x 1000 slab) is cut into side-by-side
    panels of consecutive layers (:func:`f_map_layout`); the figure is sized so that
    a bead is large enough to see, the tick labels do not overlap, and one colour bar
    as tall as the panels serves all of them.

    Parameters
    ----------
    networks : Networks
        The network ``index`` of it is drawn.
    index : int
        Which network (default the first).
    rows : (int or None, int or None), optional
        Layers ``z0 <= z < z1`` drawn (default all).
    panels : int, optional
        Number of panels (default: chosen from the aspect ratio).
    vmax : float, optional
        Dark end of the colour scale (default: the 99.5th percentile of ``f`` in
        the rows drawn).
    cmap : str or matplotlib.colors.Colormap
        Colour map (default ``"Greys"``).
    title : str, optional
        Figure title (default: the piling, the sampler, the contact law).

    Returns
    -------
    matplotlib.figure.Figure
        Save it with ``bbox_inches="tight"`` (the colour bar sits beside the last
        panel).

    Examples
    --------
    >>> import granlp as gl
    >>> from granlp.plotting import f_map_figure
    >>> nets = gl.SequentialBuilder(gl.Problem.create(gl.slab(15, 1000), 0.4)).run(1, seed=1)
    >>> fig = f_map_figure(nets)                        # doctest: +SKIP
    >>> fig.savefig("map.png", bbox_inches="tight")     # doctest: +SKIP
    """
    import matplotlib.pyplot as plt

    g = networks.geometry
    layout = f_map_layout(g, rows, panels)
    z0, z1 = layout[0][0], layout[-1][1]
    f = networks.f[index, z0:z1][g.mask[z0:z1]]
    f = f[np.isfinite(f)]
    if vmax is None:
        vmax = float(np.percentile(f, 99.5)) if f.size else 1.0
    x = _positions(g)[g.mask]
    span_x = float(x.max() - x.min()) + 1.2
    span_y = max((b - a) for a, b in layout) * _SIN60 + 1.2
    # inches per bead diameter, so that the figure is at most about 15 x 10 inches
    # (tick labels and colour bar need about 0.6 and 1.2 inches)
    k = len(layout)
    pad = 0.6 if k > 1 else 1.0
    scale = min((15.0 - 1.2 - pad * k) / (k * span_x), 9.0 / span_y, 0.25)
    w = max(k * (span_x * scale + pad) + 1.2, 4.0)
    h = max(span_y * scale + 1.2, 3.0)
    fig, axes = plt.subplots(1, k, figsize=(w, h), squeeze=False, constrained_layout=True)
    axes = axes[0]
    per = max(b - a for a, b in layout)
    for n, (ax, (a, b)) in enumerate(zip(axes, layout)):
        plot_f_map(networks, ax=ax, vmax=vmax, cmap=cmap, colorbar=False, rows=(a, b), index=index, title=False)
        # every panel spans the same number of layers, so that all have one height
        ax.set_ylim((a + per - 1) * _SIN60 + 0.6, a * _SIN60 - 0.6)
        ax.tick_params(labelsize=8 if k > 1 else 10)
        if n:
            ax.set_ylabel("")
        if k > 1:
            ax.set_xlabel("x" if g.kind != "heap" else "x from centre")
    # one colour bar beside the last panel, exactly as tall as the panels
    last = axes[-1]
    frac = 0.15 / max(span_x * scale, 0.1)
    cax = last.inset_axes([1.0 + min(frac, 0.3), 0.0, frac, 1.0])
    fig.colorbar(last.collections[-1], cax=cax, label="f = C/<C(z)>")
    if title is None:
        title = (f"f = C/<C(z)> of one {networks.sampler} network: {g.describe()}, {_law_text(networks)}"
                 + (f", layers {z0}-{z1 - 1}" if (z0, z1) != (0, g.depth) else ""))
    import textwrap

    fig.suptitle(textwrap.fill(title, width=max(int(w * 11), 30)), fontsize=10)
    return fig
