"""Skeletal augmentations keep the kinematics they promise (unimate_jax.data.augment)."""
import numpy as np
import pytest

from unimate_jax import rotations
from unimate_jax.data import augment as aug
from unimate_jax.skeleton import Skeleton, descriptors

from conftest import CHICKEN_BVH


def _random_rotations(rng, t, j, scale=0.6):
    return rotations.axis_angle_to_quat(rng.normal(scale=scale, size=(t, j, 3)))


@pytest.fixture(scope="module")
def posed():
    """A 14-joint BFS tree with chains (degree-2 joints), a branch and leaves; facing = (5, 9)."""
    #          0
    #        / | \
    #       1  2  3
    #       |  |  |
    #       4  5  6
    #      / \ |  |
    #     7  8 9  10
    #     |       |
    #    11      12 - 13
    parents = [0, 0, 0, 0, 1, 2, 3, 4, 4, 5, 6, 7, 10, 12]
    rng = np.random.default_rng(0)
    offsets = rng.normal(size=(14, 3))
    offsets[0] = (0.0, 1.0, 0.0)
    skel, order = Skeleton.from_parents(parents, offsets, [f"j{i}" for i in range(14)],
                                        end_sites=[(13, (0.0, 0.1, 0.0))])
    assert (order == np.arange(14)).all()
    t = 9
    rot = _random_rotations(rng, t, 14)
    root = rng.normal(size=(t, 3))
    std = tuple(f"std{i}" for i in range(14))
    return aug.Posed(skel, std, rot, root, (5, 9, "rule"))


def _by_name(p: aug.Posed):
    pos = aug.positions_from_rotations(p.skeleton, p.rotations, p.root_positions)
    return {n: pos[:, i] for i, n in enumerate(p.skeleton.names)}, pos


def _world_rot(p: aug.Posed):
    tr = np.broadcast_to(p.skeleton.offsets, p.rotations.shape[:-1] + (3,)).copy()
    tr[:, 0] = p.root_positions
    from unimate_jax import kinematics
    wr = kinematics.forward_kinematics(p.skeleton.parents, p.rotations, tr)[0]
    return {n: wr[:, i] for i, n in enumerate(p.skeleton.names)}


def _check_bfs_and_names(p: aug.Posed):
    skel = p.skeleton
    assert len(p.standard_names) == skel.num_joints == p.rotations.shape[1]
    depth = skel.depths
    assert (np.diff(depth) >= 0).all(), "joints must stay in BFS order"
    d = descriptors(skel, 8, p.standard_names)  # recomputed on the new tree
    assert d.num_joints == skel.num_joints and d.relations.shape == (skel.num_joints,) * 2
    assert d.eigvecs.shape == (skel.num_joints, 8)


def _facing_names(p: aug.Posed):
    return tuple(p.skeleton.names[i] for i in p.facing[:2])


def test_remove_joints_keeps_survivors_exact(posed):
    before, _ = _by_name(posed)
    seen_removed = set()
    for s in range(20):
        out = aug.remove_joints(posed, np.random.default_rng(s), max_fraction=0.6)
        _check_bfs_and_names(out)
        after, _ = _by_name(out)
        removed = set(posed.skeleton.names) - set(out.skeleton.names)
        assert removed and removed <= {posed.skeleton.names[j] for j in posed.skeleton.leaves}
        assert "j9" not in removed  # facing pair protected (j9 is a leaf)
        seen_removed |= removed
        for n, p in after.items():
            np.testing.assert_allclose(p, before[n], atol=1e-6)
        assert _facing_names(out) == ("j5", "j9") and out.facing[2] == "rule"
        # standardised names travel with their joints
        for i, n in enumerate(out.skeleton.names):
            assert out.standard_names[i] == "std" + n[1:]
        # the end site of a removed leaf disappears with it
        assert len(out.skeleton.end_sites) == (0 if "j13" in removed else 1)
    assert seen_removed == {"j8", "j11", "j13"}


def test_remove_prefers_short_bones(posed):
    offsets = posed.skeleton.offsets.copy()
    offsets[8] *= 0.01 / np.linalg.norm(offsets[8])  # j8 becomes a tiny leaf bone
    offsets[[11, 13]] *= 1.0 / np.linalg.norm(offsets[[11, 13]], axis=-1, keepdims=True)
    p = posed._replace(skeleton=posed.skeleton.with_offsets(offsets))
    counts = {"j8": 0, "j11": 0, "j13": 0}
    for s in range(200):
        out = aug.remove_joints(p, np.random.default_rng(s), max_fraction=0.33)  # exactly one
        removed = set(p.skeleton.names) - set(out.skeleton.names)
        assert len(removed) == 1
        for n in removed & counts.keys():
            counts[n] += 1
    assert counts["j8"] > 5 * max(counts["j11"] + counts["j13"], 1)


def test_add_joints_keeps_original_exact(posed):
    before, _ = _by_name(posed)
    wr_before = _world_rot(posed)
    for s in range(10):
        out = aug.add_joints(posed, np.random.default_rng(s), max_fraction=0.5, max_joints=20)
        _check_bfs_and_names(out)
        assert posed.skeleton.num_joints < out.skeleton.num_joints <= 20
        after, _ = _by_name(out)
        wr_after = _world_rot(out)
        for n in posed.skeleton.names:
            np.testing.assert_allclose(after[n], before[n], atol=1e-6)
            np.testing.assert_allclose(wr_after[n], wr_before[n], atol=1e-6)
        names = out.skeleton.names
        for i, n in enumerate(names):
            if n.endswith("_split"):
                child = n[:-len("_split")]
                c = names.index(child)
                assert out.skeleton.parents[c] == i
                np.testing.assert_allclose(out.rotations[:, i], [[1, 0, 0, 0]] * len(out.rotations))
                assert out.standard_names[i] == out.standard_names[c]  # documented naming
                # the split is a fraction of the original bone, collinear with it
                o_old = posed.skeleton.offsets[posed.skeleton.names.index(child)]
                f = out.skeleton.offsets[i] @ o_old / (o_old @ o_old)
                assert 0.3 <= f <= 0.7
                np.testing.assert_allclose(out.skeleton.offsets[i] + out.skeleton.offsets[c], o_old)
        assert _facing_names(out) == ("j5", "j9")
        assert out.skeleton.diameter() == pytest.approx(posed.skeleton.diameter())
    full = aug.add_joints(posed, np.random.default_rng(0), max_joints=14)
    assert full is posed  # no room under the joint cap


def test_pool_static_joints_is_exact(posed):
    rot = posed.rotations.copy()
    rot[:, [1, 3, 6, 12]] = rot[0, [1, 3, 6, 12]]  # static degree-2 joints
    p = posed._replace(rotations=rot)
    before, _ = _by_name(p)
    wr_before = _world_rot(p)
    pooled_any = set()
    for s in range(10):
        out = aug.pool_joints(p, np.random.default_rng(s), fraction=0.7, max_angle=1e-9)
        _check_bfs_and_names(out)
        removed = set(p.skeleton.names) - set(out.skeleton.names)
        assert removed and removed <= {"j1", "j3", "j6", "j12"}
        pooled_any |= removed
        after, _ = _by_name(out)
        wr_after = _world_rot(out)
        for n in out.skeleton.names:
            np.testing.assert_allclose(after[n], before[n], atol=1e-6)
            np.testing.assert_allclose(wr_after[n], wr_before[n], atol=1e-6)
        assert _facing_names(out) == ("j5", "j9")
    assert pooled_any == {"j1", "j3", "j6", "j12"}


def test_pool_moving_joints_keeps_rotations_and_bound(posed):
    """World rotations exact; positions within sum 2 sin(theta/2)|o_child| over pooled joints."""
    before, _ = _by_name(posed)
    wr_before = _world_rot(posed)
    skel = posed.skeleton
    anc = skel.ancestor_matrix()
    for s in range(10):
        out = aug.pool_joints(posed, np.random.default_rng(s), fraction=0.5, max_angle=np.pi)
        removed = [skel.names.index(n) for n in set(skel.names) - set(out.skeleton.names)]
        assert removed and all(len(skel.children(j)) == 1 for j in removed)
        assert 5 not in removed and 0 not in removed
        after, _ = _by_name(out)
        wr_after = _world_rot(out)
        for n in out.skeleton.names:
            np.testing.assert_allclose(wr_after[n], wr_before[n], atol=1e-6)
        # the bound, for each chain of pooled joints composed top-down
        for n in out.skeleton.names:
            k = skel.names.index(n)
            bound = 0.0
            for j in sorted(removed):
                if anc[k, j]:
                    # composed rotation of j at pooling time: product over pooled ancestors in its chain
                    q = posed.rotations[:, j]
                    a = skel.parents[j]
                    while a in removed:
                        q = rotations.quat_mul(posed.rotations[:, a], q)
                        a = skel.parents[a]
                    mean = aug._mean_quat(q)
                    theta = aug._angle_to(q, mean).max()
                    (c,) = skel.children(j)
                    bound += 2 * np.sin(theta / 2) * np.linalg.norm(skel.offsets[c])
            err = np.linalg.norm(after[n] - before[n], axis=-1).max()
            assert err <= bound + 1e-9
        unpooled = [n for n in out.skeleton.names
                    if not any(anc[skel.names.index(n), j] for j in removed)]
        for n in unpooled:
            np.testing.assert_allclose(after[n], before[n], atol=1e-9)
    # a moving joint over the angle limit is not pooled at all
    assert aug.pool_joints(posed, np.random.default_rng(0), max_angle=1e-6) is posed


def test_bone_length_perturbation(posed):
    rng = np.random.default_rng(3)
    out = aug.perturb_bone_lengths(posed, rng, 0.9, 1.1)
    np.testing.assert_array_equal(out.rotations, posed.rotations)
    ratio = out.skeleton.bone_lengths[1:] / posed.skeleton.bone_lengths[1:]
    assert ((ratio >= 0.9) & (ratio <= 1.1)).all() and np.std(ratio) > 0.01
    # direction of every bone unchanged, topology unchanged
    cos = np.sum(out.skeleton.offsets[1:] * posed.skeleton.offsets[1:], -1) / (
        out.skeleton.bone_lengths[1:] * posed.skeleton.bone_lengths[1:])
    np.testing.assert_allclose(cos, 1.0)
    np.testing.assert_array_equal(out.skeleton.parents, posed.skeleton.parents)
    # the root moves only by one vertical constant that keeps the lowest point on the ground
    shift = out.root_positions - posed.root_positions
    np.testing.assert_allclose(shift[:, [0, 2]], 0.0)
    np.testing.assert_allclose(shift[:, 1], shift[0, 1])
    _, p0 = _by_name(posed)
    _, p1 = _by_name(out)
    assert p1[..., 1].min() == pytest.approx(p0[..., 1].min())
    end_ratio = np.linalg.norm(out.skeleton.end_sites[0][1]) / np.linalg.norm(posed.skeleton.end_sites[0][1])
    assert end_ratio == pytest.approx(ratio[13 - 1])


def test_apply_augmentations_respects_probabilities(posed):
    cfg = aug.default_config()
    cfg.p_remove, cfg.p_add, cfg.p_pool, cfg.p_bone_length = 0.0, 0.0, 0.0, 0.0
    out, applied = aug.apply_augmentations(posed, np.random.default_rng(0), cfg)
    assert out is posed and applied == []
    cfg.p_remove, cfg.p_add, cfg.p_pool, cfg.p_bone_length = 1.0, 1.0, 1.0, 1.0
    cfg.pool_max_angle_deg = 180.0
    out, applied = aug.apply_augmentations(posed, np.random.default_rng(0), cfg)
    assert applied == ["remove", "pool", "add", "bone_length"]
    _check_bfs_and_names(out)
    assert _facing_names(out) == ("j5", "j9")
    again, _ = aug.apply_augmentations(posed, np.random.default_rng(0), cfg)
    np.testing.assert_array_equal(again.rotations, out.rotations)  # deterministic given the rng
    assert again.skeleton.key == out.skeleton.key


# --------------------------------------------------------------------------- augment() on real data
@pytest.fixture(scope="module")
def chicken_record():
    """A real Truebones clip (41 joints), canonicalised and encoded as the shards store it."""
    from unimate_jax import motion, names
    from unimate_jax.data.shards import ClipRecord
    from unimate_jax.io.bvh import load_bvh

    anim = load_bvh(CHICKEN_BVH)  # the bundled clip: no ../shared needed
    raw = list(anim.skeleton.names)
    std = tuple(names.standardize(raw))
    can = motion.canonicalize(anim, names.facing_pair(list(std), raw))
    feats = motion.encode(can.animation, can.facing, canonical=False)[:24].astype(np.float32)
    return ClipRecord("chicken_walk", "truebones", "chicken", can.animation.skeleton, std,
                      can.facing, feats, ("a chicken walks forward",))


def _only(name, **extra):
    cfg = aug.default_config()
    for n, _ in aug.AUGMENTATIONS:
        cfg[f"p_{n}"] = 1.0 if n == name else 0.0
    cfg.update(extra)
    return cfg


def _fk(features, skel):
    from unimate_jax import kinematics, motion
    return kinematics.world_positions(motion.decode(features, skel))


@pytest.mark.parametrize("name", ["remove", "add", "pool", "bone_length"])
def test_augment_recomputes_consistent_features(chicken_record, name):
    rec = chicken_record
    cfg = _only(name, pool_max_angle_deg=12.0)
    skel, std, feats = aug.augment(rec, np.random.default_rng(1), cfg)
    assert feats.dtype == np.float32 and feats.shape == (24, skel.num_joints, 12)
    assert len(std) == skel.num_joints and np.isfinite(feats).all()
    assert skel.diameter() == pytest.approx(1.0)  # re-canonicalised
    if name == "remove":
        assert skel.num_joints < rec.skeleton.num_joints
    elif name == "add":
        assert skel.num_joints > rec.skeleton.num_joints
    elif name == "pool":
        assert skel.num_joints < rec.skeleton.num_joints
    else:
        assert skel.num_joints == rec.skeleton.num_joints
    assert descriptors(skel, 8, std).num_joints == skel.num_joints
    # the stored non-root positions are the FK positions of the decoded clip (self-consistency)
    pos = _fk(feats, skel)
    np.testing.assert_allclose(feats[:, 1:, 1], pos[:, 1:, 1], atol=1e-5)  # world height
    np.testing.assert_allclose(feats[:, 0, :3], pos[:, 0], atol=1e-5)
    if name in ("remove", "add"):
        # surviving joints move exactly as before, up to the re-normalising scale
        kept = [rec.skeleton.names.index(n) for n in skel.names if n in rec.skeleton.names]
        mine = [i for i, n in enumerate(skel.names) if n in rec.skeleton.names]
        before = _fk(rec.features, rec.skeleton)[:, kept]
        keep = np.isin(np.arange(rec.skeleton.num_joints), kept)
        d_new = rec.skeleton.prune(keep)[0].diameter() if name == "remove" else 1.0
        np.testing.assert_allclose(pos[:, mine] * d_new, before, atol=1e-5)
        # local rotations of the survivors are untouched
        np.testing.assert_allclose(feats[:, mine[1:], 3:9], rec.features[:, kept[1:], 3:9], atol=1e-5)


def test_augment_without_firing_returns_record(chicken_record):
    cfg = _only("none")
    skel, std, feats = aug.augment(chicken_record, np.random.default_rng(0), cfg)
    assert skel is chicken_record.skeleton and feats is chicken_record.features


def test_consistency_check_rejects_broken_features(chicken_record):
    from unimate_jax import motion
    rec = chicken_record
    anim = motion.decode(rec.features, rec.skeleton)
    assert aug.check_consistency(anim, rec.features, tol=1e-4) < 1e-4
    bad = rec.features.copy()
    bad[:, 0, :3] += 0.05  # a root trajectory that FK of the clip does not reproduce
    with pytest.raises(aug.AugmentationRejected, match="decode"):
        aug.check_consistency(anim, bad, tol=1e-4)
    bad[0, 3, 4] = np.nan
    with pytest.raises(aug.AugmentationRejected, match="NaN"):
        aug.check_consistency(anim, bad, tol=1e-4)
