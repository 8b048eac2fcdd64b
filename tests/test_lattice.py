import numpy as np
import pytest

import nanogel_jax as ng
from nanogel_jax.lattice import bond_census, build_topology, initial_bonds


@pytest.mark.parametrize("rows,cols", [(5, 10), (10, 10), (12, 15)])
def test_counts(rows, cols):
    t = build_topology(rows, cols)
    assert t.n_units == rows * cols
    assert t.n_nodes == 7 * rows * cols
    assert t.n_intra == 12 * rows * cols
    assert t.positions0.shape == (rows * cols, 7, 2)
    # intra springs all rest at Delta: spokes and ring edges of length 1
    spoke = np.linalg.norm(t.positions0[:, 1:] - t.positions0[:, :1], axis=-1)
    ring = np.linalg.norm(np.roll(t.positions0[:, 1:], -1, axis=1) - t.positions0[:, 1:], axis=-1)
    np.testing.assert_allclose(spoke, 1.0, atol=1e-12)
    np.testing.assert_allclose(ring, 1.0, atol=1e-12)


@pytest.mark.parametrize("intra_counts,cap", [(True, 2), (False, 5)])
@pytest.mark.parametrize("pick_order", ["shortest", "random"])
def test_valence_cap_respected(intra_counts, cap, pick_order):
    t = build_topology(5, 10, intra_counts=intra_counts, pick_order=pick_order)
    assert t.inter_valence == cap
    bonds = initial_bonds(t, seed=3)
    per_node = np.bincount(bonds.ravel(), minlength=t.n_perimeter)
    assert per_node.max() <= cap
    unit = t.perimeter_unit()
    assert np.all(unit[bonds[:, 0]] != unit[bonds[:, 1]])
    d = np.linalg.norm(t.perimeter_positions0[bonds[:, 1]] - t.perimeter_positions0[bonds[:, 0]],
                       axis=1)
    assert np.all(d < t.r_cut)
    # greedy and maximal: no candidate left whose both ends still have free valence
    cand = t.candidate_pairs(t.r_cut)
    free = cap - per_node
    assert not np.any((free[cand[:, 0]] > 0) & (free[cand[:, 1]] > 0) &
                      ~np.isin(cand[:, 0] * 10**6 + cand[:, 1], bonds[:, 0] * 10**6 + bonds[:, 1]))


def test_shortest_first_census_12x15():
    """With the intra springs counting (2 inter-unit bonds per node, the other reading),
    the 12x15 network: every horizontal neighbour pair has its r=1 bond, every vertical
    pair its four bonds, and only the outer rows keep r=sqrt(3) diagonal bonds."""
    t = build_topology(12, 15, intra_counts=True)
    census = bond_census(t, initial_bonds(t, 0))
    assert census == {
        "horizontal r=1.000": 12 * 14,
        "horizontal r=1.732": 2 * 2 * 14,
        "vertical r=1.300": 2 * 11 * 15,
        "vertical r=1.640": 2 * 11 * 15,
    }
    assert sum(census.values()) == 884


def test_default_valence_reading_bonds_every_candidate():
    """5 inter-unit bonds per node: the cap never binds in preparation step 1."""
    t = build_topology(12, 15)
    assert t.inter_valence == 5 and not t.intra_counts
    assert len(initial_bonds(t, 0)) == len(t.candidate_pairs(t.r_cut)) == 1500


def test_seeded_ties():
    # one row with the intra springs counted (cap 2): the sqrt(3) diagonals tie and
    # compete (with the default cap of 5 every candidate is bonded and nothing competes)
    t = build_topology(1, 6, intra_counts=True)
    a, b = initial_bonds(t, 0), initial_bonds(t, 0)
    np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(initial_bonds(t, s), a) for s in range(1, 8))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(rows=0, cols=5), "rows must be >= 1"),
        (dict(rows=3, cols=0), "cols must be >= 1"),
        (dict(rows=3, cols=3, row_gap=-1.0), "row_gap"),
        (dict(rows=3, cols=3, valence=0), r"valence >= 1\)"),
        (dict(rows=3, cols=3, valence=3, intra_counts=True), r"valence >= 4\)"),
        (dict(rows=3, cols=3, pick_order="tallest"), "pick_order"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_topology(**kwargs)


def test_bad_types():
    with pytest.raises(TypeError, match="rows must be an integer"):
        build_topology(2.5, 4)
    with pytest.raises(ValueError, match="rows must be >= 1"):
        ng.make_model(0, 4)


def _brute_force_pairs(t, r_max, pp):
    """Every perimeter pair of different units closer than r_max, from all distances."""
    unit = t.perimeter_unit()
    d = np.linalg.norm(pp[:, None, :] - pp[None, :, :], axis=-1)
    i, j = np.nonzero(np.triu((d < r_max - 1e-9) & (unit[:, None] != unit[None, :]), 1))
    return np.stack([i, j], axis=1).astype(np.int32)


@pytest.mark.parametrize("rows,cols,row_gap", [(1, 1, 1.3), (3, 5, 1.3), (12, 15, 1.3),
                                               (5, 7, 0.2), (4, 4, 3.0)])
def test_candidate_search_equals_all_distances(rows, cols, row_gap):
    """The k-d tree search lists exactly the pairs (and in the order) of the all-distances
    search, on the lattice (where many pairs sit exactly at r_c = 2) and on jittered
    positions; the per-node counts for memory estimates bound the true counts from above
    by at most the node's own unit (5) and the pairs at exactly r_max."""
    t = build_topology(rows, cols, row_gap=row_gap)
    rng = np.random.default_rng(rows * cols)
    for r_max in (1.0001, 2.0, 2.2, 3.7, 50.0):
        for pp in (t.perimeter_positions0,
                   t.perimeter_positions0 + rng.normal(0, 0.3, t.perimeter_positions0.shape)):
            pos = None if pp is t.perimeter_positions0 else pp
            got = t.candidate_pairs(r_max, pos)
            want = _brute_force_pairs(t, r_max, pp)
            assert got.dtype == want.dtype and got.shape == want.shape
            np.testing.assert_array_equal(got, want)
        true = np.bincount(t.candidate_pairs(r_max).ravel(), minlength=t.n_perimeter)
        bound = t.candidate_counts(r_max)
        d = np.linalg.norm(t.perimeter_positions0[:, None] - t.perimeter_positions0[None],
                           axis=-1)
        at_cut = (np.abs(d - r_max) < 1e-9).sum(axis=1)
        assert np.all(bound >= true) and np.all(bound - true <= 5 + at_cut)
