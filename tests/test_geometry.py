import math

import numpy as np
import pytest

import granlp as gl


def draw(geometry):
    """ASCII picture of a geometry at the beads' true positions x = i + z/2."""
    rows = []
    for z in range(geometry.depth):
        line = [" "] * (2 * geometry.width + geometry.depth + 2)
        for i in np.flatnonzero(geometry.mask[z]):
            line[int(round(2 * (i + z / 2)))] = "o"
        rows.append("".join(line).rstrip())
    return "\n".join(rows)


def test_heap_drawing_base_7():
    h = gl.heap(7)
    assert draw(h) == "\n".join(["        o", "     o o o o", "  o o o o o o o"])
    assert h.mask.sum(axis=1).tolist() == [1, 4, 7]


def test_heap_slope_is_30_degrees():
    h = gl.heap(101)
    assert h.depth == 34
    x = h.x()
    left = np.array([x[z][h.mask[z]].min() for z in range(h.depth)])
    right = np.array([x[z][h.mask[z]].max() for z in range(h.depth)])
    # each edge recedes 1.5 diameters per row of height sin 60
    assert np.allclose(np.diff(left), -1.5) and np.allclose(np.diff(right), 1.5)
    slope = math.degrees(math.atan(math.sin(math.pi / 3) / 1.5))
    assert slope == pytest.approx(30.0)
    # centred: all rows share the same centre
    assert np.allclose(left + right, left[0] + right[0])


def test_heap_every_bead_rests_on_two():
    h = gl.heap(40)
    lr, ll = h.lower_columns()
    inner = h.mask[:-1]
    assert np.all(lr[:-1][inner] >= 0) and np.all(ll[:-1][inner] >= 0)
    # edge beads of the heap miss upper neighbours; the top row receives the lid only
    assert np.any(h.upper_left[1:][h.mask[1:]] < 0)


def test_slab_neighbours_are_cyclic():
    s = gl.slab(5, 3)
    assert s.upper_left[1].tolist() == [0, 1, 2, 3, 4]
    assert s.upper_right[1].tolist() == [1, 2, 3, 4, 0]
    lr, ll = s.lower_columns()
    assert ll[0].tolist() == [4, 0, 1, 2, 3] and lr[0].tolist() == [0, 1, 2, 3, 4]
    assert np.all(lr[-1] == -1)


def test_layer_load_and_overload():
    s = gl.slab(4, 3, lid=2.0, overload=(1, 5.0))
    assert s.lid.tolist() == [2.0, 7.0, 2.0, 2.0]
    assert s.layer_load().tolist() == [17.0, 21.0, 25.0]


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: gl.slab(0, 10), "width must be an integer >= 1"),
        (lambda: gl.slab(15, -3), "depth must be an integer >= 1"),
        (lambda: gl.slab(2.5, 3), "width must be an integer"),
        (lambda: gl.slab(15, 10, lid=float("nan")), "finite"),
        (lambda: gl.slab(15, 10, lid=-1.0), r"lid must be a finite number in \[0, "),
        (lambda: gl.slab(15, 10, weight=float("nan")), "weight"),
        (lambda: gl.slab(15, 10, overload=(20, 1.0)), r"overload bead i must be a top bead in 0\.\.14 .*got 20"),
        (lambda: gl.heap(0), "base must be an integer >= 1"),
    ],
)
def test_bad_geometry_input(call, match):
    with pytest.raises(gl.InvalidParameterError, match=match):
        call()
