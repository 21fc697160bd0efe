"""skin_rig: weights, geometry and orientation of the capsule mesh; the bundled demo GLB."""
from pathlib import Path

import numpy as np
import pytest

from unimate_jax.animation import Animation
from unimate_jax.data import zoo
from unimate_jax.data.skinning import SkinningError, main, make_demo_asset, skin_rig
from unimate_jax.io import load_gltf
from unimate_jax.skeleton import Skeleton

BUNDLED = Path(__file__).resolve().parents[1] / "unimate_jax/assets/demo_quadruped.glb"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    path = tmp_path_factory.mktemp("skin") / "demo.glb"
    return make_demo_asset(path), path


def _bones(skel):
    """(B, 2, 3) rest segments and (B, 2) joint pairs: parent->child bones and End Site bones."""
    rest = skel.rest_positions
    segs = [(rest[skel.parents[k]], rest[k]) for k in range(1, skel.num_joints)]
    pairs = [(int(skel.parents[k]), k) for k in range(1, skel.num_joints)]
    for k, off in skel.end_sites:
        segs.append((rest[k], rest[k] + np.asarray(off)))
        pairs.append((k, k))
    return np.asarray(segs), np.asarray(pairs)


def _segment_distance(points, segs):
    """(N, B) distance from every point to every segment."""
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    t = np.einsum("nba,ba->nb", points[:, None] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12)
    closest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=-1)


def _check_mesh(asset):
    import trimesh

    w = asset.weights
    assert w.shape == (asset.num_vertices, 4) and asset.joints.shape == w.shape
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-12)
    assert w.min() >= 0.0
    mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    parts = mesh.split(only_watertight=True)
    assert len(parts) >= asset.skeleton.num_joints - 1  # one closed part per bone, plus the root
    assert all(p.volume > 0 for p in parts)  # every part's triangles face outward


def test_weights_and_closed_outward_mesh(demo):
    asset, _ = demo
    assert asset.skeleton.num_joints == 28 and 2000 < len(asset.faces) < 4000
    _check_mesh(asset)
    # Every joint that owns a bone moves some vertex (nothing left unskinned but leaf joints).
    _, pairs = _bones(asset.skeleton)
    assert set(pairs[:, 0]) <= set(asset.joints[asset.weights > 0].ravel())


def test_every_vertex_is_near_the_bones_that_move_it(demo):
    asset, _ = demo
    skel = asset.skeleton
    segs, pairs = _bones(skel)
    size = np.ptp(np.concatenate([skel.rest_positions, segs[:, 1]]), 0).max()
    dist = _segment_distance(asset.vertices, segs)  # (V, B)
    touches = np.zeros((skel.num_joints, len(segs)), bool)  # bones ending at a joint
    touches[pairs[:, 0], np.arange(len(segs))] = True
    touches[pairs[:, 1], np.arange(len(segs))] = True
    near = np.where(touches[asset.joints], dist[:, None, :], np.inf).min(-1)  # (V, 4)
    assert near[asset.weights > 0].max() <= 0.1 * size


def test_glb_round_trip_and_rest_pose_identity(demo):
    asset, path = demo
    loaded = load_gltf(path)
    assert loaded.skeleton.names == asset.skeleton.names
    assert loaded.skeleton.num_joints == asset.skeleton.num_joints
    np.testing.assert_array_equal(loaded.skeleton.parents, asset.skeleton.parents)
    scale = np.abs(asset.vertices).max()
    np.testing.assert_allclose(loaded.vertices, asset.vertices, atol=1e-6 * scale)
    np.testing.assert_array_equal(loaded.faces, asset.faces)
    np.testing.assert_allclose(loaded.weights, asset.weights, atol=1e-6)
    skel = loaded.skeleton
    rest = Animation(skel, np.tile([1.0, 0, 0, 0], (2, skel.num_joints, 1)),
                     np.tile(skel.offsets[0], (2, 1)), 30.0)
    np.testing.assert_allclose(loaded.deform(rest), np.broadcast_to(loaded.vertices, (2,) + loaded.vertices.shape),
                               atol=1e-9 * scale)


def test_bundled_demo_asset_is_what_the_generator_writes(demo):
    asset, _ = demo
    assert BUNDLED.stat().st_size < 1_000_000
    bundled = load_gltf(BUNDLED)
    assert bundled.skeleton.names == asset.skeleton.names
    assert bundled.skeleton.names[0] == "mixamorig:Hips"
    np.testing.assert_allclose(bundled.vertices, asset.vertices, atol=1e-5 * np.abs(asset.vertices).max())
    np.testing.assert_array_equal(bundled.faces, asset.faces)
    np.testing.assert_array_equal(bundled.joints, asset.joints)


@pytest.mark.parametrize("family", ["biped", "spider", "snake", "fish", "robot_arm", "desk_lamp"])
def test_skin_rig_other_families(family):
    rig = zoo.make_rig(family, np.random.default_rng(1))
    _check_mesh(skin_rig(rig.skeleton, segments=6))


def test_single_joint_and_bad_parameters():
    skel = Skeleton(np.zeros(1, np.int32), np.zeros((1, 3)), ["root"])
    ball = skin_rig(skel)
    _check_mesh(ball)
    assert (ball.joints == 0).all()
    with pytest.raises(SkinningError, match="segments"):
        skin_rig(skel, segments=2)
    with pytest.raises(SkinningError, match="radius_scale"):
        skin_rig(skel, radius_scale=0.0)


def test_main_writes_the_glb(tmp_path, capsys):
    out = tmp_path / "sub" / "demo.glb"
    assert main(["--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"glTF"
    assert "28 joints" in capsys.readouterr().out
