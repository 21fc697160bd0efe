"""The procedural zoo: determinism, real BVH round trip, names / facing, and motion semantics."""
import json
from pathlib import Path

import numpy as np
import pytest

from unimate_jax import kinematics, motion, names
from unimate_jax import rotations as rot
from unimate_jax.data import zoo
from unimate_jax.io.bvh import load_bvh

FRAMES = 40
EXPECTED_FACING = {"biped": "lateral", "quadruped": "lateral", "hexapod": "lateral", "spider": "lateral",
                   "crab": "lateral", "fish": "lateral", "bird": "lateral", "snake": "body_axis",
                   "robot_arm": "empty", "desk_lamp": "empty"}


@pytest.fixture(scope="session")
def zoo_dir(tmp_path_factory):
    """Every family with each of its motions once (one skeleton per family)."""
    out = tmp_path_factory.mktemp("zoo")
    for family, motions in zoo.FAMILY_MOTIONS.items():
        zoo.make_zoo(out / family, families=[family], clips_per_family=len(motions), frames=FRAMES,
                     seed=3, skeletons_per_family=1)
    return out


def _clip(zoo_dir, family, motion_name):
    hits = sorted((zoo_dir / family).glob(f"{family}_*/{motion_name}_*.bvh"))
    assert hits, (family, motion_name)
    anim = load_bvh(hits[0])
    caps = json.loads((zoo_dir / family / "captions.json").read_text())
    rel = hits[0].relative_to(zoo_dir / family).as_posix()
    return anim, caps[rel]


def _files(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_different_seed_differs(tmp_path):
    kw = dict(families=["biped", "snake"], clips_per_family=2, frames=12)
    zoo.make_zoo(tmp_path / "a", seed=7, **kw)
    zoo.make_zoo(tmp_path / "b", seed=7, **kw)
    zoo.make_zoo(tmp_path / "c", seed=8, **kw)
    a, b, c = _files(tmp_path / "a"), _files(tmp_path / "b"), _files(tmp_path / "c")
    assert len(a) == 5 and a == b  # 4 clips + captions.json
    assert a.keys() == c.keys() and any(a[k] != c[k] for k in a if k.endswith(".bvh"))
    # A family's files do not depend on which other families were generated.
    zoo.make_zoo(tmp_path / "d", seed=7, families=["snake"], clips_per_family=2, frames=12)
    d = _files(tmp_path / "d")
    assert all(d[k] == a[k] for k in d if k.endswith(".bvh"))
    assert not list((tmp_path / "a").rglob(".*"))  # no temp files left behind


def test_every_family_round_trips_and_faces_as_expected(zoo_dir):
    for family, motions in zoo.FAMILY_MOTIONS.items():
        caps = json.loads((zoo_dir / family / "captions.json").read_text())
        assert len(caps) == len(motions)
        assert all(len(v) >= 3 and len(set(v)) == len(v) for v in caps.values())
        assert {k.split("/")[1].rsplit("_", 1)[0] for k in caps} == set(motions)
        anim = load_bvh(zoo_dir / family / sorted(caps)[0])
        raw = list(anim.skeleton.names)
        std = names.standardize(raw)
        pair = names.facing_pair(std, raw)
        kind = pair.source if pair.source in ("body_axis", "empty") else "lateral"
        assert kind == EXPECTED_FACING[family], (family, pair)
        rest = anim.skeleton.rest_positions
        if kind == "lateral":  # the character faces +z, so its right side is -x
            assert rest[pair.right, 0] < rest[pair.left, 0], family
        if kind == "body_axis":
            assert rest[pair.right, 2] > rest[pair.left, 2]  # head in front of the tail
        # In the zoo frame the facing rule gives +z at the first frame.
        if kind != "empty":
            pos = kinematics.world_positions(anim)
            f = motion.pair_direction(pos[0], pair)
            assert f[2] > 0.9 * np.linalg.norm(f), family


def test_generated_clip_equals_its_bvh(zoo_dir, tmp_path):
    rig = zoo.make_rig("quadruped", np.random.default_rng(0))
    clip = zoo.make_clip(rig, "walk", np.random.default_rng(1), frames=10)
    from unimate_jax.io.bvh import save_bvh
    save_bvh(tmp_path / "w.bvh", clip.animation)
    back = load_bvh(tmp_path / "w.bvh")
    np.testing.assert_allclose(kinematics.world_positions(back), kinematics.world_positions(clip.animation),
                               atol=1e-4)


def _root_yaw(anim):
    """Yaw (rad, + = counter-clockwise from above) of the root's +z axis."""
    fwd = rot.quat_apply(anim.rotations[:, 0], np.array([0.0, 0.0, 1.0]))
    return np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))


def _facing_yaw(anim):
    raw = list(anim.skeleton.names)
    pair = names.facing_pair(names.standardize(raw), raw)
    f = motion.pair_direction(kinematics.world_positions(anim), pair)
    return np.unwrap(np.arctan2(f[:, 0], f[:, 2]))


@pytest.mark.parametrize("family", ["biped", "quadruped", "hexapod", "spider", "crab", "bird"])
def test_walk_moves_forward_with_alternating_legs(zoo_dir, family):
    anim, caps = _clip(zoo_dir, family, "walk")
    assert "forward" in caps[0]
    d = anim.skeleton.diameter()
    root = anim.root_positions
    assert root[-1, 2] - root[0, 2] > 0.1 * d
    assert abs(root[-1, 0] - root[0, 0]) < 0.02 * d
    assert np.all(np.diff(root[:, 2]) > 0)  # steadily forward
    # The first pair of legs swings in anti-phase: foot z relative to the root.
    pos = kinematics.world_positions(anim)
    raw = list(anim.skeleton.names)
    pair = names.facing_pair(names.standardize(raw), raw)
    leaf = {}
    for side in (pair.left, pair.right):
        j = side
        while anim.skeleton.children(j):
            j = anim.skeleton.children(j)[0]
        leaf[side] = pos[:, j, 2] - pos[:, 0, 2]
    corr = np.corrcoef(leaf[pair.left], leaf[pair.right])[0, 1]
    assert corr < -0.3, corr


@pytest.mark.parametrize("family", ["biped", "quadruped", "spider", "snake", "fish", "bird"])
def test_turns_yaw_the_right_way(zoo_dir, family):
    left, caps_l = _clip(zoo_dir, family, "turn_left")
    right, caps_r = _clip(zoo_dir, family, "turn_right")
    assert "left" in caps_l[0] and "right" in caps_r[0]
    assert _root_yaw(left)[-1] > np.radians(45)   # counter-clockwise seen from above
    assert _root_yaw(right)[-1] < -np.radians(45)
    assert _facing_yaw(left)[-1] > np.radians(30)  # the body (facing pair) turns with it
    assert _facing_yaw(right)[-1] < -np.radians(30)


@pytest.mark.parametrize("family", ["biped", "quadruped", "spider", "bird", "desk_lamp"])
def test_jump_lifts_the_root_and_lands(zoo_dir, family):
    anim, caps = _clip(zoo_dir, family, "jump")
    y = anim.root_positions[:, 1]
    assert y.max() - y[0] > 0.05 * anim.skeleton.diameter()
    assert abs(y[-1] - y[0]) < 0.02 * anim.skeleton.diameter()
    assert "jump" in caps[0] or "hop" in caps[0]


@pytest.mark.parametrize("family", ["biped", "hexapod", "crab", "snake", "fish"])
def test_stand_still_stays_in_place_but_breathes(zoo_dir, family):
    anim, caps = _clip(zoo_dir, family, "stand_still")
    d = anim.skeleton.diameter()
    root = anim.root_positions
    assert np.abs(root[:, [0, 2]] - root[0, [0, 2]]).max() < 1e-6 * d
    assert np.abs(_root_yaw(anim)).max() < np.radians(1)
    pos = kinematics.world_positions(anim)
    disp = np.linalg.norm(pos - pos[:1], axis=-1).max() / d
    assert 0.01 < disp < 0.15  # alive, but far from locomotion


def test_other_motions_do_what_the_caption_says(zoo_dir):
    # lie down: the root ends low.
    for family, ratio in (("biped", 0.4), ("quadruped", 0.6)):
        anim, _ = _clip(zoo_dir, family, "lie_down")
        assert anim.root_positions[-1, 1] < ratio * anim.root_positions[0, 1]
    # wave: the named hand ends up above the head's base while the other stays low.
    anim, caps = _clip(zoo_dir, "biped", "wave")
    side = "Left" if "left" in caps[0] else "Right"
    pos = kinematics.world_positions(anim)
    std = names.standardize(list(anim.skeleton.names))
    hand, other = std.index(f"{side} Hand"), std.index(f"{'Right' if side == 'Left' else 'Left'} Hand")
    neck = std.index("Neck")
    mid = FRAMES // 2
    assert pos[mid, hand, 1] > pos[mid, neck, 1] > pos[mid, other, 1]
    # slither / swim: forward along +z.
    for family, m in (("snake", "slither"), ("fish", "swim")):
        anim, caps = _clip(zoo_dir, family, m)
        assert anim.root_positions[-1, 2] - anim.root_positions[0, 2] > 0.05 * anim.skeleton.diameter()
    # rotate base: yaw sign as captioned.
    anim, caps = _clip(zoo_dir, "robot_arm", "rotate_base")
    sign = 1 if "left" in caps[0] else -1
    assert sign * _root_yaw(anim)[-1] > np.radians(45)
    # wag tail: the tail tip swings to both sides.
    anim, _ = _clip(zoo_dir, "quadruped", "wag_tail")
    std = names.standardize(list(anim.skeleton.names))
    tip = max(j for j, n in enumerate(std) if n == "Tail")
    x = kinematics.world_positions(anim)[:, tip, 0]
    assert x.min() < -0.02 * anim.skeleton.diameter() < 0.02 * anim.skeleton.diameter() < x.max()
    # flap wings: wing tips go up and down.
    anim, _ = _clip(zoo_dir, "bird", "flap_wings")
    std = names.standardize(list(anim.skeleton.names))
    tip = max(j for j, n in enumerate(std) if n == "Left Wing")
    y = kinematics.world_positions(anim)[:, tip, 1] - anim.root_positions[:, 1]
    assert np.ptp(y) > 0.1 * anim.skeleton.diameter()


def test_bad_arguments_raise_zoo_errors(tmp_path):
    with pytest.raises(zoo.ZooError, match="unknown zoo family 'dragon'"):
        zoo.make_zoo(tmp_path, families=["dragon"])
    rig = zoo.make_rig("robot_arm", np.random.default_rng(0))
    with pytest.raises(zoo.ZooError, match="does not apply"):
        zoo.make_clip(rig, "walk", np.random.default_rng(0))


def test_cli_main(tmp_path, capsys):
    from unimate_jax import cli
    assert cli.main(["zoo", "--out", str(tmp_path), "--families", "fish", "--clips-per-family", "2",
                     "--frames", "8"]) == 0
    assert "wrote 2 clips" in capsys.readouterr().out
    assert len(list(tmp_path.rglob("*.bvh"))) == 2


@pytest.mark.parametrize("family", zoo.FAMILIES)
def test_naming_styles_respell_names_but_keep_what_the_rules_read(family):
    """Every style (but 'unnamed') standardises to the builder names' labels and facing pair."""
    from unimate_jax import motion, names

    base = zoo.make_rig(family, np.random.default_rng(5))
    std = names.standardize(base.skeleton.names)
    pair = names.facing_pair(std, base.skeleton.names)
    for style in zoo.NAME_STYLES:
        rig = zoo.restyle(base, style)
        raw = rig.skeleton.names
        assert rig.style == style and len(set(raw)) == len(raw)
        np.testing.assert_array_equal(rig.skeleton.parents, base.skeleton.parents)
        if style == "unnamed":
            assert raw[0] == "Bone" and raw[1] == "Bone.001"
            continue
        # Object parts have labels outside the vocabulary; Mixamo's aliases ('LeftLeg' is a shin)
        # are a humanoid convention, so only a biped keeps every label under them.
        if family not in ("robot_arm", "desk_lamp") and (style != "mixamo" or family == "biped"):
            # Conventions may refine a label (3ds Max 'Finger0' is a thumb), never change most;
            # the humanoid-derived ones spell a quadruped's front legs as arms.
            arms = (zoo.ARM_NAMED_FRONT_LEGS if style in zoo.ARM_FRONT_LEG_STYLES else {})
            front = {i for i, n in enumerate(base.skeleton.names) if zoo.split_side(n)[1] in arms}
            same = np.mean([a == b for i, (a, b) in enumerate(zip(names.standardize(raw), std)) if i not in front])
            assert same >= 0.9, (style, same)
        # The facing pair may pick another mirrored part; the facing direction must not change.
        got = names.facing_pair(names.standardize(raw), raw)
        rest = base.skeleton.rest_positions
        want, have = motion.pair_direction(rest, pair), motion.pair_direction(rest, got)
        if not want.any():
            assert not have.any(), style
        else:
            cos = want @ have / (np.linalg.norm(want) * np.linalg.norm(have) + 1e-12)
            assert cos > 0.99, (style, got)


def test_make_zoo_draws_styles_per_skeleton(tmp_path):
    summary = zoo.make_zoo(tmp_path, families=["biped"], clips_per_family=8, frames=4,
                           skeletons_per_family=8, name_styles=("blender", "unreal", "mixamo"))
    styles = {c["skeleton"]: c["style"] for c in summary.clips}
    assert set(styles.values()) <= {"blender", "unreal", "mixamo"} and len(set(styles.values())) > 1
    with pytest.raises(zoo.ZooError, match="unknown naming style"):
        zoo.make_zoo(tmp_path / "x", families=["biped"], name_styles=("klingon",))
    from unimate_jax.io import load_bvh

    first = summary.clips[0]
    names_in_file = load_bvh(tmp_path / first["path"]).skeleton.names
    assert {"blender": ".L", "unreal": "_l", "mixamo": "mixamorig:"}[first["style"]] in "".join(names_in_file)


@pytest.mark.parametrize("family", ["biped", "quadruped", "hexapod", "spider", "crab", "bird"])
def test_scripted_walks_plant_their_feet_and_travel_at_the_root_speed(family):
    """Stance feet stay put (the old sinusoidal swing skated on 0.8-1.0 of the near-ground frames;
    now at most 0.05 for walks and 0.1 for runs over 30 seeds), and the feet keep up with the root."""
    from unimate_jax.metrics import foot_contact as fc

    speeds = {}
    for seed in range(3):
        rig = zoo.make_rig(family, np.random.default_rng([seed, 1]))
        tips = [leg.joints[-1] for leg in rig.group("legs")]  # hexapod and crab legs have no foot names
        for m in ("walk", "run"):
            if m not in zoo.FAMILY_MOTIONS[family]:
                continue
            clip = zoo.make_clip(rig, m, np.random.default_rng([seed, 2]), frames=60)
            anim = clip.animation
            rest = anim.skeleton.rest_positions
            length = fc.rest_root_height(rest)
            pos = kinematics.world_positions(anim)
            bar = 0.1 if m == "walk" else 0.2
            metrics = fc.foot_contact_metrics(pos, tips, length, ground=fc.ground_height(rest), fps=anim.fps)
            assert metrics.skate < bar, (m, seed, metrics)
            std = names.standardize(list(anim.skeleton.names))
            if fc.contact_joints(std, anim.skeleton.parents):  # the metric's own contact joints
                assert fc.animation_foot_contact(anim, std).skate < bar, (m, seed)
            # In stance (a tip at its rest height) the tip does not move at all.
            for t in tips:
                down = np.abs(pos[:, t, 1] - rest[t, 1]) < 1e-3 * length
                assert down.mean() > 0.4, (m, anim.skeleton.names[t])
                step = np.linalg.norm(np.diff(pos[:, t, ::2], axis=0), axis=-1)[down[1:] & down[:-1]]
                assert step.max() < 1e-6 * length, (m, anim.skeleton.names[t])
            # The root moves at the speed the steps are matched to, and the feet travel with it.
            root = anim.root_positions[-1, 2] - anim.root_positions[0, 2]
            assert root == pytest.approx(clip.info["speed"] * 59 / zoo.FPS, rel=1e-9)
            np.testing.assert_array_less(np.abs((pos[-1, tips, 2] - pos[0, tips, 2]) / root - 1), 0.5)
            speeds.setdefault(m, []).append(clip.info["speed"] / length)
    if "run" in speeds:
        assert np.mean(speeds["run"]) > 1.5 * np.mean(speeds["walk"])


def test_zoo_quadruped_front_feet_are_contact_joints_unless_named_as_arms():
    from unimate_jax.metrics import foot_contact as fc

    base = zoo.make_rig("quadruped", np.random.default_rng(0))
    for style, feet in ((None, 4), ("blender", 4), ("unreal", 4), ("truebones", 2), ("mixamo", 2)):
        rig = base if style is None else zoo.restyle(base, style)
        std = names.standardize(list(rig.skeleton.names))
        assert len(fc.contact_joints(std, rig.skeleton.parents)) == feet, style
