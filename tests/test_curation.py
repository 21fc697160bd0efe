"""The curation pipeline (Alg. 1) on a small zoo with planted bad clips, on glTF, and on Truebones."""
import json
from pathlib import Path

import numpy as np
import pytest

from unimate_jax import kinematics
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.data import captions as captions_lib
from unimate_jax.data import curation, zoo
from unimate_jax.data.shards import ShardedDataset
from unimate_jax.io.bvh import load_bvh, save_bvh
from unimate_jax.skeleton import Skeleton

# The real Truebones chicken clips shipped in the package (Walk, EggLaying, IdlePecking).
CHICKEN = Path(__file__).resolve().parents[1] / "unimate_jax/assets/truebones_chicken"
FAMILIES = ["biped", "snake", "robot_arm"]


def _wrap_in_container(anim: Animation, yaw: float, shift) -> Animation:
    """Puts a static 'Scene' root above the clip's root (a yaw + horizontal shift), FK-equivalent."""
    s = anim.skeleton
    parents = [-1] + [0] + [int(p) + 1 for p in s.parents[1:]]
    offsets = np.concatenate([[shift], s.offsets])
    skel, order = Skeleton.from_parents(parents, offsets, ("Scene",) + s.names,
                                        [(j + 1, off) for j, off in s.end_sites])
    q = rot.yaw_quat(np.asarray(yaw))
    t = anim.num_frames
    rots = np.concatenate([np.tile(q, (t, 1, 1)), anim.rotations], axis=1)[:, order]
    # The child's local frame is the container's: undo the container transform on the old root.
    rots[:, 1] = rot.quat_mul(rot.quat_conj(q), anim.rotations[:, 0])
    root = np.tile(np.asarray(shift, float), (t, 1))
    child = rot.quat_apply(rot.quat_conj(q), anim.root_positions - root)
    local = np.broadcast_to(skel.offsets, (t, skel.num_joints, 3)).copy()
    local[:, 1] = child
    return Animation(skel, rots, root, anim.fps, local, anim.name)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """A small zoo plus planted clips: static, teleporting (implausible), corrupt, container root."""
    root = tmp_path_factory.mktemp("src")
    zoo.make_zoo(root / "zoo", families=FAMILIES, clips_per_family=3, frames=24, seed=1)
    walk = load_bvh(root / "zoo" / "biped_0" / "walk_0.bvh")
    extra = root / "extra"
    still = walk.replace(rotations=np.tile(walk.rotations[:1], (walk.num_frames, 1, 1)),
                         root_positions=np.tile(walk.root_positions[:1], (walk.num_frames, 1)))
    save_bvh(extra / "static_0" / "still.bvh", still)
    jump = walk.root_positions.copy()
    jump[12:, 0] += 3.0 * walk.skeleton.diameter()  # a 3-diameter teleport in one frame
    save_bvh(extra / "glitch_0" / "teleport.bvh", walk.replace(root_positions=jump))
    save_bvh(extra / "container_0" / "walk.bvh", _wrap_in_container(walk, 0.7, (30.0, 0.0, -12.0)))
    (extra / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    (extra / "captions.csv").write_text('clip,caption\ncontainer_0/walk.bvh,"A person walks, boxed."\n')
    return root


@pytest.fixture(scope="module")
def curated(sources, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    report = curation.preprocess([sources], out)
    return out, report


def _stage(report, name):
    return report.stages[name]


def test_report_counts_and_reasons(curated, sources):
    out, report = curated
    n_zoo = 3 * len(FAMILIES)
    assert (_stage(report, "load").kept, _stage(report, "load").discarded) == (n_zoo + 3, 1)
    assert _stage(report, "static").discarded == 1 and _stage(report, "static").reasons == {"static": 1}
    assert _stage(report, "implausible").reasons == {"root speed": 1}
    assert _stage(report, "root_realignment").modified == 1
    assert report.summary["clips_in"] == n_zoo + 3 and report.summary["clips_out"] == n_zoo + 1
    files = {f["path"]: f for f in json.loads((out / "report.json").read_text())["files"]}
    broken = files[f"{sources.name}/extra/broken.bvh"]
    assert broken["status"] == "skipped" and broken["stage"] == "load"
    assert "broken.bvh" in broken["reason"] and str(sources.parent) not in broken["reason"]
    still = files[f"{sources.name}/extra/static_0/still.bvh"]["clips"][0]
    assert still["status"] == "discarded" and still["reason"].startswith("static")
    assert files[f"{sources.name}/extra/container_0/walk.bvh"]["realigned_roots"] == ["Scene"]
    table = report.table()
    assert "implausible" in table and "root speed x1" in table


def test_records_carry_captions_types_and_canonical_features(curated, sources):
    out, _ = curated
    ds = ShardedDataset(out)
    caps = json.loads((sources / "zoo" / "captions.json").read_text())
    by_id = {ds.clip_ids[i]: ds[i] for i in range(len(ds))}
    for rel, expected in caps.items():
        rec = by_id[f"{sources.name}/zoo/{rel}"]
        assert rec.captions == tuple(expected)
        assert rec.skeleton_type == rel.split("/")[0].rsplit("_", 1)[0]  # biped_0/ -> biped
        assert abs(rec.skeleton.diameter() - 1.0) < 1e-9  # canonical scale
        np.testing.assert_allclose(rec.features[0, 0, [0, 2]], 0.0, atol=1e-6)  # first root at the origin
    assert set(ds.skeleton_types) == set(FAMILIES) | {"container"}
    boxed = by_id[f"{sources.name}/extra/container_0/walk.bvh"]
    assert boxed.captions == ("A person walks, boxed.",)
    # Realignment is FK-exact and canonicalisation removes the container's yaw and shift, so the
    # wrapped clip has the features of the plain one.
    plain = by_id[f"{sources.name}/zoo/biped_0/walk_0.bvh"]
    assert boxed.skeleton.names == plain.skeleton.names
    np.testing.assert_allclose(boxed.features, plain.features, atol=1e-4)


def test_rerun_is_byte_identical(curated, sources, tmp_path):
    out, _ = curated
    curation.preprocess([sources], tmp_path)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(p.name for p in tmp_path.iterdir())
    for n in names:
        assert (out / n).read_bytes() == (tmp_path / n).read_bytes(), n


def test_truebones_chicken(tmp_path):
    """The packaged clips plus a T-pose (the Truebones release has one; the package does not ship
    it): a still rest pose of the same rig, which the static filter discards."""
    src = tmp_path / "Chicken"
    src.mkdir()
    for clip in sorted(CHICKEN.glob("*.bvh")):
        (src / clip.name).write_bytes(clip.read_bytes())
    walk = load_bvh(CHICKEN / "Chicken_Walk.bvh")
    still = np.zeros_like(walk.rotations[:60])
    still[..., 0] = 1.0
    save_bvh(src / "Chicken_TPOSE.bvh", Animation(walk.skeleton, still, np.repeat(walk.root_positions[:1], 60, 0),
                                                  walk.fps, None, "tpose"))
    out = tmp_path / "out"
    report = curation.preprocess([src], out)
    files = {Path(f["path"]).name: f for f in report.files}
    tpose = files["Chicken_TPOSE.bvh"]["clips"][0]
    assert tpose["status"] == "discarded" and tpose["stage"] == "static"
    assert report.summary["clips_out"] == 3 and _stage(report, "static").discarded == 1
    ds = ShardedDataset(out)
    recs = {Path(r.clip_id).name: r for r in ds}
    assert recs["Chicken_Walk.bvh"].captions[0] == "A chicken walks."
    assert recs["Chicken_EggLaying.bvh"].captions[0] == "A chicken lays an egg."
    assert set(ds.skeleton_types) == {"Chicken"}
    walk = recs["Chicken_Walk.bvh"]
    assert walk.features.shape == (90, 41, 12) and walk.facing.source == "thigh"


def test_gltf_phantom_joints_and_zero_weight_root(tmp_path):
    from unimate_jax.io.asset import RiggedAsset
    from unimate_jax.io.gltf import save_gltf

    rig = zoo.make_rig("biped", np.random.default_rng(0))
    clip = zoo.make_clip(rig, "walk", np.random.default_rng(1), frames=20).animation
    s = rig.skeleton
    # Armature (zero weight, one child) -> the biped; plus a zero-weight helper leaf under the head.
    head = s.names.index("Head") if "Head" in s.names else s.num_joints - 1
    parents = [-1, 0] + [int(p) + 1 for p in s.parents[1:]] + [head + 1]
    offsets = np.concatenate([[[0.0, 0.0, 0.0]], s.offsets, [[0.0, 5.0, 0.0]]])
    skel, order = Skeleton.from_parents(parents, offsets, ("Armature",) + s.names + ("IK_Helper",))
    t, j = clip.num_frames, skel.num_joints
    rots = np.zeros((t, j, 4))
    rots[..., 0] = 1.0
    rots[:, 1:j - 1] = clip.rotations
    rots = rots[:, order]
    # The Armature carries the trajectory (so only its zero weight makes it spurious).
    anim = Animation(skel, rots, clip.root_positions - s.offsets[0], 30.0, name="walk")
    real = [k for k, n in enumerate(skel.names) if n not in ("Armature", "IK_Helper")]
    verts = skel.rest_positions[real]
    joints = np.zeros((len(real), 4), np.int64)
    joints[:, 0] = real
    weights = np.zeros((len(real), 4))
    weights[:, 0] = 1.0
    asset = RiggedAsset(skel, verts, np.zeros((0, 3), np.int64), joints, weights, [anim])
    save_gltf(tmp_path / "src" / "rig_0" / "walker.glb", asset, anim)
    report = curation.preprocess([tmp_path / "src"], tmp_path / "out")
    entry = report.files[0]
    assert entry["realigned_roots"] == ["Armature"] and entry["pruned_joints"] == ["IK_Helper"]
    rec = ShardedDataset(tmp_path / "out")[0]
    assert rec.skeleton.names == s.names
    from unimate_jax import motion, names
    std = names.standardize(list(s.names))
    direct = motion.encode(clip, names.facing_pair(std, list(s.names)))
    np.testing.assert_allclose(rec.features, direct, atol=1e-4)  # the GLB path gives the same clip


def test_realign_and_prune_helpers_preserve_world_motion():
    rig = zoo.make_rig("quadruped", np.random.default_rng(2))
    anim = zoo.make_clip(rig, "walk", np.random.default_rng(3), frames=8).animation
    boxed = _wrap_in_container(anim, -1.1, (4.0, 2.0, 1.0))
    skel, clips, removed, _ = curation.realign_root(boxed.skeleton, [boxed], None)
    assert removed == ["Scene"] and skel.names == anim.skeleton.names
    np.testing.assert_allclose(kinematics.world_positions(clips[0]),
                               kinematics.world_positions(boxed)[:, 1:], atol=1e-8)
    # A moving root is never removed.
    assert curation.realign_root(anim.skeleton, [anim], None)[2] == []
    # Phantoms: a zero-weight leaf chain goes, a zero-weight joint with weighted children stays.
    w = np.ones(anim.num_joints)
    tail = [k for k, n in enumerate(anim.skeleton.names) if n.startswith("Tail")]
    w[tail] = 0.0
    w[anim.skeleton.parents[tail[0]]] = 0.0  # Hips: zero weight but has weighted children
    pskel, pclips, pruned = curation.prune_phantoms(anim.skeleton, [anim], w)
    assert sorted(pruned) == sorted(anim.skeleton.names[k] for k in tail)
    assert pskel.num_joints == anim.num_joints - len(tail) and pclips[0].rotations.shape[1] == pskel.num_joints


def test_caption_files_and_label_defaults(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "captions.json").write_text(json.dumps({
        "a/Fox_Run.bvh": ["A fox runs."], "Fox_Jump": {"captions": ["A fox jumps."], "skeleton_type": "Fox"}}))
    (tmp_path / "b.csv").write_text("clip,caption\nFox_Sit,A fox sits.\nFox_Sit,The fox sits down.\n")
    index = captions_lib.CaptionIndex()
    index.add_file(tmp_path / "captions.json")
    index.add_file(tmp_path / "b.csv")
    assert index.lookup(tmp_path / "a" / "Fox_Run.bvh", tmp_path).captions == ("A fox runs.",)
    hit = index.lookup(tmp_path / "a" / "Fox_Jump.bvh", tmp_path)
    assert hit.captions == ("A fox jumps.",) and hit.skeleton_type == "Fox"
    assert index.lookup(tmp_path / "x" / "Fox_Sit.bvh", tmp_path).captions == ("A fox sits.", "The fox sits down.")
    assert index.lookup(tmp_path / "Fox_Walk.bvh", tmp_path) is None
    assert captions_lib.default_captions("IdlePecking", "chicken")[0] == "A chicken pecks in place."
    assert captions_lib.default_captions("Standard Run (2)", "person")[0] == "A person runs."
    assert captions_lib.default_captions("Zorble", "owl")[0] == "An owl performs a zorble motion."
    (tmp_path / "bad.csv").write_text("clip,caption\nonly-one-column\n")
    with pytest.raises(captions_lib.CaptionError, match="bad.csv: line 2"):
        captions_lib.load_caption_file(tmp_path / "bad.csv")
    (tmp_path / "bad.json").write_text('{"x": []}')
    with pytest.raises(captions_lib.CaptionError, match="key 'x'"):
        captions_lib.load_caption_file(tmp_path / "bad.json")


def test_cli_errors_and_config_variants(tmp_path, capsys, sources):
    from unimate_jax import cli

    assert cli.main(["preprocess", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "source not found" in capsys.readouterr().err
    cfg = Path(__file__).resolve().parents[1] / "configs" / "curation.py"
    src = sources / "zoo" / "snake_0"
    assert cli.main(["preprocess", str(src), "--out", str(tmp_path / "o"), "--quiet",
                     "--config", f"{cfg}:strict", "--set", "static_threshold=50.0"]) == 2
    assert "no clip survived" in capsys.readouterr().err  # every snake clip is now "static"
    assert cli.main(["preprocess", str(src), "--out", str(tmp_path / "o"), "--config", f"{cfg}:no_filter"]) == 0
    out = capsys.readouterr().out
    assert "static" in out and "wrote" in out
    with pytest.raises(curation.CurationError, match="unknown curation config key"):
        curation.preprocess([src], tmp_path / "p", {"static_treshold": 1.0})


def test_a_reader_bug_is_not_filed_as_a_corrupt_file(tmp_path, monkeypatch, sources):
    """Bad files (FormatError, OSError) are reported and skipped; any other exception from a
    reader is a bug in this package and propagates instead of reading "corrupt file"."""
    from unimate_jax import io

    src = sources / "zoo" / "snake_0"

    def buggy(path):
        raise TypeError("unsupported operand")

    monkeypatch.setattr(io, "load", buggy)
    with pytest.raises(TypeError, match="unsupported operand"):
        curation.preprocess([src], tmp_path / "out")

    def unreadable(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(io, "load", unreadable)
    with pytest.raises(curation.CurationError, match="no clip survived"):
        curation.preprocess([src], tmp_path / "out2")
    report = json.loads((tmp_path / "out2" / "report.json").read_text())
    assert all(f["status"] == "skipped" and "Permission denied" in f["reason"] for f in report["files"])


def test_skin_joint_count_reads_the_json_only(tmp_path):
    from unimate_jax.io.errors import GLTFError
    from unimate_jax.io.gltf import skin_joint_count

    doc = {"asset": {"version": "2.0"}, "skins": [{"joints": [1, 2, 3]}, {"joints": [3, 4]}]}
    (tmp_path / "a.gltf").write_text(json.dumps(doc))
    assert skin_joint_count(tmp_path / "a.gltf") == 4  # distinct nodes over both skins
    (tmp_path / "b.gltf").write_text(json.dumps({"skins": [{"joints": "x"}]}))
    with pytest.raises(GLTFError, match="malformed skins"):
        skin_joint_count(tmp_path / "b.gltf")
