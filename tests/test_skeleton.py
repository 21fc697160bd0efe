"""Skeleton trees: BFS order, pruning, diameter and descriptors on hand-worked trees."""
import numpy as np
import pytest

from unimate_jax import skeleton as sk
from unimate_jax.skeleton import Skeleton, SkeletonError


def _tree(parents, offsets=None):
    j = len(parents)
    offsets = np.ones((j, 3)) if offsets is None else offsets
    return Skeleton.from_parents(parents, offsets, [f"j{i}" for i in range(j)])[0]


PATH4 = [-1, 0, 1, 2]          # 0-1-2-3
STAR5 = [-1, 0, 0, 0, 0]       # centre 0 with four leaves
BINARY7 = [-1, 0, 0, 1, 1, 2, 2]


def test_bfs_reorder_from_scrambled_input():
    # Input in DFS order with the root last: parents refer to input indices.
    parents = [4, 0, 4, 2, -1]  # 4 root; children 0, 2; 0 -> 1; 2 -> 3
    offsets = np.arange(15, dtype=float).reshape(5, 3)
    names = ["a", "a1", "b", "b1", "root"]
    skel, order = Skeleton.from_parents(parents, offsets, names)
    assert skel.names == ("root", "a", "b", "a1", "b1")
    assert list(skel.parents) == [0, 0, 0, 1, 2]
    np.testing.assert_array_equal(skel.offsets, offsets[order])
    # Rest positions follow the chain root -> a -> a1 whatever the input order.
    pos = skel.rest_positions
    assert np.allclose(pos[skel.names.index("a1")], offsets[4] + offsets[0] + offsets[1])


@pytest.mark.parametrize("parents, message", [
    ([-1, -1, 0], "exactly one root"),
    ([1, 2, 0], "exactly one root"),       # a pure cycle has no root
    ([-1, 2, 1], "unreachable"),           # 1 <-> 2 cycle beside the root
    ([-1, 0, 7], "outside"),
])
def test_impossible_trees_are_rejected(parents, message):
    with pytest.raises(SkeletonError, match=message):
        Skeleton.from_parents(parents, np.zeros((len(parents), 3)), [str(i) for i in range(len(parents))])


def test_non_finite_offsets_and_bad_order_rejected():
    with pytest.raises(SkeletonError, match="non-finite"):
        Skeleton([0, 0], [[0, 0, 0], [np.nan, 0, 0]], ["a", "b"])
    with pytest.raises(SkeletonError, match="BFS"):
        Skeleton([0, 2, 0], np.zeros((3, 3)), ["a", "b", "c"])


def test_diameter_is_longest_weighted_path():
    path = _tree(PATH4, np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]], float))
    assert path.diameter() == pytest.approx(6.0)
    # Star: the two longest spokes.
    star = _tree(STAR5, np.array([[9, 9, 9], [1, 0, 0], [0, 4, 0], [0, 0, 2], [3, 0, 0]], float))
    assert star.diameter() == pytest.approx(7.0)
    # Binary tree with unit-length bones: leaf-root-leaf = 4.
    binary = _tree(BINARY7, np.tile([[1.0, 0, 0]], (7, 1)))
    assert binary.diameter() == pytest.approx(4.0)
    # The longest path need not pass through the root.
    offs = np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0], [5, 0, 0], [0.1, 0, 0]], float)
    lopsided = _tree([-1, 0, 1, 1, 0], offs)  # root-1 (0.1), 1-2 (5), 1-3 (5), root-4 (0.1)
    assert lopsided.diameter() == pytest.approx(10.0)


def test_hops_depths_relations_on_binary_tree():
    t = _tree(BINARY7)
    assert list(t.depths) == [0, 1, 1, 2, 2, 2, 2]
    hops = t.hop_distances()
    assert hops[3, 4] == 2 and hops[3, 5] == 4 and hops[0, 6] == 2 and hops[1, 1] == 0
    np.testing.assert_array_equal(hops, hops.T)
    rel = t.relations()
    assert rel[3, 1] == sk.REL_PARENT and rel[1, 3] == sk.REL_CHILD
    assert rel[3, 4] == sk.REL_SIBLING and rel[1, 2] == sk.REL_SIBLING
    assert rel[3, 0] == sk.REL_ANCESTOR and rel[0, 3] == sk.REL_DESCENDANT
    assert rel[3, 5] == sk.REL_OTHER and rel[1, 5] == sk.REL_OTHER
    assert rel[0, 1] == sk.REL_CHILD and rel[1, 0] == sk.REL_PARENT
    assert np.all(np.diag(rel) == sk.REL_SELF)
    # Mirror relations: parent <-> child, ancestor <-> descendant, symmetric others.
    mirror = {sk.REL_PARENT: sk.REL_CHILD, sk.REL_CHILD: sk.REL_PARENT,
              sk.REL_ANCESTOR: sk.REL_DESCENDANT, sk.REL_DESCENDANT: sk.REL_ANCESTOR,
              sk.REL_SIBLING: sk.REL_SIBLING, sk.REL_OTHER: sk.REL_OTHER, sk.REL_SELF: sk.REL_SELF}
    assert all(rel[j, i] == mirror[rel[i, j]] for i in range(7) for j in range(7))
    # Hop distance 1 exactly for parent/child, 2 for siblings and grandparents.
    assert np.all((hops == 1) == np.isin(rel, [sk.REL_PARENT, sk.REL_CHILD]))


def test_star_hops():
    hops = _tree(STAR5).hop_distances()
    expected = 2 * (1 - np.eye(5, dtype=int))
    expected[0, 1:] = expected[1:, 0] = 1
    np.testing.assert_array_equal(hops, expected)


@pytest.mark.parametrize("parents", [PATH4, STAR5, BINARY7, [-1, 0, 1, 1, 0, 4, 5, 5, 2]])
def test_laplacian_eigen_identities(parents):
    t = _tree(parents)
    j = t.num_joints
    vecs, vals = t.laplacian_eigenvectors(m=j - 1)
    lap = np.diag(t.adjacency().sum(1)) - t.adjacency()
    np.testing.assert_allclose(lap @ vecs, vecs * vals[None], atol=1e-5)
    np.testing.assert_allclose(vecs.T @ vecs, np.eye(j - 1), atol=1e-5)
    np.testing.assert_allclose(vecs.sum(0), 0.0, atol=1e-5)  # orthogonal to the constant u0
    assert np.all(np.diff(vals) >= -1e-6) and vals[0] > 1e-6  # a tree is connected
    # Effective resistance from the full spectrum equals the hop distance on a tree.
    scaled = vecs / np.sqrt(vals)[None]
    reff = ((scaled[:, None] - scaled[None]) ** 2).sum(-1)
    np.testing.assert_allclose(reff, t.hop_distances(), atol=1e-4)


def test_path_and_star_spectra_closed_form():
    j = 6
    path = _tree(list(range(-1, j - 1)))
    _, vals = path.laplacian_eigenvectors(m=j - 1)
    np.testing.assert_allclose(vals, 2 - 2 * np.cos(np.pi * np.arange(1, j) / j), atol=1e-5)
    _, vals = _tree(STAR5).laplacian_eigenvectors(m=4)
    np.testing.assert_allclose(vals, [1, 1, 1, 5], atol=1e-5)


def test_eigenvectors_zero_padded_and_sign_fixed():
    t = _tree(PATH4)
    vecs, vals = t.laplacian_eigenvectors(m=8)
    assert vecs.shape == (4, 8) and vals.shape == (8,)
    assert np.all(vecs[:, 3:] == 0) and np.all(vals[3:] == 0)
    pivots = np.argmax(np.abs(vecs[:, :3]), axis=0)
    assert np.all(vecs[pivots, np.arange(3)] > 0)
    single = _tree([-1])
    v1, l1 = single.laplacian_eigenvectors(m=8)
    assert v1.shape == (1, 8) and not v1.any() and not l1.any()


def test_prune_removes_subtrees_and_keeps_bfs():
    t = _tree(BINARY7)
    keep = np.ones(7, bool)
    keep[1] = False  # removes 1 and its children 3, 4
    pruned, kept = t.prune(keep)
    assert list(kept) == [0, 2, 5, 6]
    assert list(pruned.parents) == [0, 0, 1, 1]
    np.testing.assert_allclose(pruned.rest_positions, t.rest_positions[kept])
    with pytest.raises(SkeletonError, match="root"):
        t.prune(np.zeros(7, bool))


def test_leaves_and_content_key():
    t = _tree(BINARY7)
    assert list(t.leaves) == [3, 4, 5, 6]
    assert t.key == _tree(BINARY7).key
    assert t.key != t.scaled(2.0).key
