"""Pictures: the f map for any aspect ratio, reference curves drawn once per Axes,
legends that name every line, readable representations."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import granlp as gl  # noqa: E402
from granlp.cli import main  # noqa: E402
from granlp.lp.envelope import Envelope, plot_envelope  # noqa: E402
from granlp.observables import ChargeDistribution, CollectionProfile, RedistributionDistribution  # noqa: E402
from granlp.plotting import f_map_figure, f_map_layout, plot_f_map  # noqa: E402


@pytest.fixture(scope="module")
def tall():
    return gl.SequentialBuilder(gl.Problem.create(gl.slab(6, 300), 0.4)).run(1, seed=5)


def test_tall_slab_is_cut_into_panels_that_cover_every_layer(tall):
    layout = f_map_layout(tall.geometry)
    assert len(layout) > 1
    assert layout[0][0] == 0 and layout[-1][1] == 300
    assert all(a[1] == b[0] for a, b in zip(layout, layout[1:]))
    for z0, z1 in layout:  # each panel at most 8 times as tall as wide
        assert (z1 - z0) * np.sqrt(3) / 2 <= 8 * 7 + 1
    assert f_map_layout(tall.geometry, rows=(250, None)) == [(250, 300)]
    assert len(f_map_layout(tall.geometry, panels=3)) == 3
    assert f_map_layout(gl.heap(31), rows=None) == [(0, gl.heap(31).depth)]


def test_f_map_figure_is_readable(tall):
    fig = f_map_figure(tall, vmax=2.5, cmap="viridis")
    w, h = fig.get_size_inches()
    assert 4 <= w <= 16.5 and 3 <= h <= 10.5 and w / h < 4
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.collections and ax.get_label() != "<colorbar>"]
    panels = [ax for ax in panels if len(ax.collections[-1].get_offsets()) > 10]
    assert len(panels) == len(f_map_layout(tall.geometry))
    assert sum(len(ax.collections[-1].get_offsets()) for ax in panels) == tall.geometry.n_beads
    heights = {round(ax.get_window_extent().height) for ax in panels}
    assert len(heights) == 1
    cbar = panels[-1].child_axes
    assert len(cbar) == 1 and abs(cbar[0].get_window_extent().height - heights.pop()) < 2
    assert panels[0].collections[-1].get_clim() == (0, 2.5)
    plt.close(fig)


def test_heap_map_measures_x_from_the_centre():
    nets = gl.SequentialBuilder(gl.Problem.create(gl.heap(21), 0.2)).run(1, seed=1)
    ax = plot_f_map(nets, rows=(-1, None))
    x = ax.collections[-1].get_offsets()[:, 0]
    assert len(x) == 21 and np.isclose(x.mean(), 0.0) and np.isclose(x.max(), 10.0)
    assert "centre" in ax.get_xlabel()
    plt.close(ax.figure)


def test_show_options(tmp_path, tall):
    path = tall.save(tmp_path / "tall.npz")
    out = tmp_path / "map.png"
    assert main(["show", path, "--out", str(out), "--rows", "100:200", "--vmax", "3", "--cmap", "magma"]) == 0
    assert out.stat().st_size > 5000
    assert main(["show", path, "--out", str(out), "--rows", "a:b"]) == 2
    assert main(["show", path, "--out", str(out), "--cmap", "no-such-map"]) == 2


def test_reference_curves_drawn_once(slab_networks):
    other = gl.QModelSampler(slab_networks.problem).run(4, seed=1)
    fig, (a, b, c) = plt.subplots(1, 3)
    for nets, label in ((slab_networks, "builder"), (other, "q-model")):
        ChargeDistribution().accumulate(nets).plot(ax=a, label=label)
        CollectionProfile().accumulate(nets).plot(ax=b, label=label)
        RedistributionDistribution().accumulate(nets).plot(ax=c, label=label)
    labels = [t for t in a.get_legend_handles_labels()[1]]
    assert labels.count(r"$4f\,e^{-2f}$ (eq. 9)") == 1 and "builder" in labels and "q-model" in labels
    assert [ln.get_gid() for ln in b.lines].count("granlp-beta-1") == 1
    assert c.get_legend_handles_labels()[1].count(r"q-model $\Pi = 1$") == 1
    # the y axis follows the data, not the mean field's 8e-8 at f = 10
    P = ChargeDistribution().accumulate(slab_networks).pdf().value
    assert a.get_ylim()[0] > 0.1 * P[P > 0].min()
    plt.close(fig)


def test_envelope_legend_names_every_line(slab_networks):
    z = slab_networks.geometry.depth - 1
    cols = np.arange(slab_networks.geometry.width)
    C = slab_networks.charge[:, z, :]
    env = Envelope(z, cols, cols + 0.5 * z, C.min(axis=0) - 1, C.max(axis=0) + 1, float(C.mean()), np.zeros(len(cols)))
    ax = plot_envelope(env, ensemble=slab_networks)
    labels = ax.get_legend().get_texts()
    named = {t.get_text() for t in labels}
    assert any("single network" in t for t in named) and "exact min to max of C over all networks (LP)" in named
    assert "ensemble median" in named
    # every line drawn is named, or looks like one that is (the other single networks)
    named_colours = {ln.get_color() for ln in ax.lines if not ln.get_label().startswith("_")}
    assert all(ln.get_color() in named_colours for ln in ax.lines)
    assert all(not c.get_label().startswith("_") for c in ax.collections)
    plt.close(ax.figure)


def test_readable_reprs():
    g = gl.slab(15, 1000)
    assert repr(g) == "Geometry(slab: width=15, depth=1000, lid=0.0, beads=15000)"
    pb = gl.Problem.create(g, 0.4)
    assert str(pb) == "15 x 1000 slab, free surface, mu = 0.4, b = 0"
    assert repr(gl.heap(101)).startswith("Geometry(heap: base=101, lid=0.0, depth=34, width=101")
    r = repr(ChargeDistribution())
    assert r == "<ChargeDistribution(edges=200 bins of 0.05 on [0, 10], depth='bottom-half') networks=0>"
    assert len(repr(CollectionProfile())) < 100


def test_networks_api_conventions(slab_networks):
    import warnings

    nets = slab_networks
    beta = nets.beta  # a property, like charge and f
    assert beta.shape == nets.charge.shape == nets.f.shape
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        old = nets.beta()  # the older spelling still works, and says so
    assert any(issubclass(x.category, DeprecationWarning) for x in w)
    assert np.array_equal(old, beta, equal_nan=True) and type(old) is np.ndarray
    assert type(np.nanmean(beta)) in (float, np.float64) and type(beta * 2) is np.ndarray
    st = nets.stress()
    assert isinstance(st, gl.network.Stress) and st._fields == ("sxx", "szz", "sxz")
    sxx, szz, sxz = st
    assert sxx is st.sxx and np.array_equal(st[1], szz)
    assert nets.problem.geometry is nets.geometry and nets.problem.law is nets.law


def test_qmodel_map_names_no_friction(slab_problem):
    nets = gl.QModelSampler(slab_problem).run(1, seed=2)
    fig = f_map_figure(nets)
    assert "mu =" not in fig._suptitle.get_text() and "scalar model" in fig._suptitle.get_text()
    plt.close(fig)
    ax = plot_f_map(nets)
    assert "mu =" not in ax.get_title()
    plt.close(ax.figure)
