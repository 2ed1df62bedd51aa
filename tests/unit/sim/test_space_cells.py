import numpy as np
import pytest

from flockenv.sim.cells import build_cell_list, cell_grid, neighbour_cell_table
from flockenv.sim.neighbors import (
    CellGeometry,
    topological_neighbours_brute,
    topological_neighbours_cells,
    verlet_list_brute,
    verlet_list_cells_serial,
)
from flockenv.sim.space import minimum_image, wrap_into
from flockenv.sim.state import lattice_positions


def test_minimum_image_edges():
    box = np.array([4.0, 6.0, 10.0])
    dr = np.array([[3.9, -5.9, 5.1], [2.0, 0.0, -5.0], [-2.1, 3.1, 0.0]])
    mi = minimum_image(dr, box)
    np.testing.assert_allclose(
        mi, [[-0.1, 0.1, -4.9], [2.0, 0.0, -5.0], [1.9, -2.9, 0.0]], atol=1e-12
    )
    assert np.all(np.abs(mi) <= box / 2 + 1e-12)


def test_fold_matches_minimum_image(rng):
    from numba import njit

    from flockenv.sim.space import fold_1d, minimum_image_1d

    @njit
    def both(d, length):
        return fold_1d(d, length, 0.5 * length), minimum_image_1d(d, length)

    for d in rng.uniform(-7.0, 7.0, 500):
        a, b = both(d, 7.0)
        assert abs(a - b) < 1e-12 or abs(abs(a) - 3.5) < 1e-12


def test_one_sided_fold_equals_the_minimum_image_of_wrapped_differences(rng):
    # The candidate loops fold d = x_j - x_i with fold_1d_toward in the one direction
    # fold_side(x_i) allows; the brute twins and the drift test use fold_1d. For
    # positions in [0, L) the two agree in value (so every squared distance is bitwise
    # the same): random pairs, and positions at 0, L/2, just below L and next to them,
    # so that d hits the thresholds +-L/2 and the ends of its range.
    from numba import njit

    from flockenv.sim.space import fold_1d, fold_1d_toward, fold_side

    @njit
    def both(xj, xi, length):
        h = 0.5 * length
        d = xj - xi
        s = fold_side(xi, length)
        return fold_1d(d, length, h), fold_1d_toward(d, s, s * length, h)

    for length in (7.0, 3.0, 0.1, 64.0, 4.0):
        h = 0.5 * length
        top = np.nextafter(length, 0.0)
        special = [0.0, 5e-324, h, np.nextafter(h, 0.0), np.nextafter(h, length), top]
        special += [np.nextafter(top, 0.0), 0.25 * length, 0.75 * length]
        xs = np.concatenate([rng.uniform(0.0, length, 60), special])
        pairs = [(a, b) for a in xs for b in xs] + list(rng.uniform(0.0, length, (3000, 2)))
        n_down = n_up = 0
        for xj, xi in pairs:
            a, b = both(float(xj), float(xi), length)
            assert a == b and np.float64(a * a).tobytes() == np.float64(b * b).tobytes(), (
                xj, xi, a, b,
            )  # fmt: skip
            assert -h <= b <= h
            n_down += a < xj - xi
            n_up += a > xj - xi
        assert n_down > 100 and n_up > 100  # both fold directions were exercised


def test_wrap_half_open():
    box = np.array([2.0, 3.0, 4.0])
    pos = np.array([[2.0, -1e-18, 4.0 + 1e-9], [-0.5, 3.5, -4.0]])
    wrap_into(pos, box)
    assert np.all(pos >= 0) and np.all(pos < box)
    np.testing.assert_allclose(pos[1], [1.5, 0.5, 0.0], atol=1e-12)


@pytest.mark.parametrize("ncell", [(1, 1, 1), (2, 3, 1), (5, 4, 6)], ids=str)
def test_neighbour_cell_table_unique(ncell):
    table, count = neighbour_cell_table(np.array(ncell))
    n_cells = int(np.prod(ncell))
    expected = int(np.prod([min(3, n) for n in ncell]))
    assert np.all(count == expected)
    for c in range(n_cells):
        row = table[c, : count[c]]
        assert len(set(row.tolist())) == count[c] and c in row


def test_cell_list_is_stable_sort(rng):
    box = np.array([5.0, 5.0, 5.0])
    pos = rng.random((300, 3)) * box
    ncell = cell_grid(box, 1.2)
    cell_of, start, parts = build_cell_list(pos, box, ncell)
    for c in range(int(np.prod(ncell))):
        members = parts[start[c] : start[c + 1]]
        assert np.all(np.diff(members) > 0)
        assert np.all(cell_of[members] == c)


@pytest.mark.parametrize(
    "box,r",
    [
        ((6.0, 6.0, 6.0), 1.6),
        ((9.0, 4.0, 5.0), 1.2),
        ((5.0, 5.0, 5.0), 2.4),
        ((3.0, 3.0, 3.0), 1.45),
    ],
    ids=["cube", "elongated", "r_near_L_over_2", "one_cell_per_side"],
)
def test_verlet_cells_equals_brute(rng, box, r):
    box = np.array(box)
    n = int(np.prod(box))
    pos = rng.random((n, 3)) * box
    o1, n1 = CellGeometry(box, r).verlet(pos)
    o2, n2 = verlet_list_brute(pos, box, r)
    o3, n3 = verlet_list_cells_serial(
        pos, box, cell_grid(box, r), *neighbour_cell_table(cell_grid(box, r)), r
    )
    assert np.array_equal(o1, o2) and np.array_equal(n1, n2)
    assert np.array_equal(o3, o2) and np.array_equal(n3, n2)
    # Symmetric relation, no self pairs.
    pairs = {(i, j) for i in range(n) for j in n2[o2[i] : o2[i + 1]]}
    assert all((j, i) in pairs for i, j in pairs) and all(i != j for i, j in pairs)


@pytest.mark.parametrize("n_c", [1, 6, 7, 20])
def test_topological_cells_equals_brute(rng, n_c):
    box = np.array([7.0, 5.0, 4.0])
    pos = rng.random((140, 3)) * box
    fast = topological_neighbours_cells(pos, box, n_c, cell_grid(box, 1.5))
    assert np.array_equal(fast, topological_neighbours_brute(pos, box, n_c))


def test_topological_ties_on_lattice():
    # Lattice: 6 neighbours at distance 1, 12 at sqrt(2): n_c = 8 must break ties by index.
    box = np.array([5.0, 5.0, 5.0])
    pos = lattice_positions(box)
    fast = topological_neighbours_cells(pos, box, 8, cell_grid(box, 1.5))
    assert np.array_equal(fast, topological_neighbours_brute(pos, box, 8))
    six = topological_neighbours_cells(pos, box, 6, cell_grid(box, 1.5))
    d = np.linalg.norm(minimum_image(pos[six[0]] - pos[0], box), axis=1)
    np.testing.assert_allclose(d, 1.0)
