"""The zero-shot applications (keyframes, in-betweening, editing, expansion, transfer) and the
joint groups, on the tiny random model: the held-value properties hold for any weights.

Shapes are kept few (8 frames; the chicken in bucket 64 at batch 1, the demo GLB in bucket 32)
so the session compiles the sampler only a handful of times.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CHICKEN_BVH, DEMO_GLB
from unimate_jax import applications as apps
from unimate_jax import io, joint_groups, kinematics
from unimate_jax.family.request import AnimateError, Request

TOL = 1e-9  # held poses: float64 round trips, relative to the rig's topology diameter


@pytest.fixture(scope="session")
def chicken_rig(animator):
    return animator.prepare(CHICKEN_BVH)


@pytest.fixture(scope="session")
def walk():
    """The chicken walk as the model represents it: its rotations and root path on the BVH's
    OFFSETs (the file's per-joint position channels differ from them by 1e-5 and are dropped)."""
    return io.load_bvh(CHICKEN_BVH).replace(local_translations=None)


def _assert_held(errors, tol=TOL):
    assert errors["rotation"] < tol and errors["position_rel"] < tol and errors["root_rel"] < tol, errors


# ----------------------------------------------------------------------------- re-expression
def test_clip_frame_puts_the_anchor_at_the_origin_facing_z_and_round_trips(animator, chicken_rig, walk):
    from unimate_jax import motion

    clip = apps.match_rig(chicken_rig, walk)
    for anchor in (0, 61):
        tf = apps.clip_frame(animator, chicken_rig, clip, anchor)
        canon = apps.to_canonical(chicken_rig, clip, tf)
        rot_w, pos_w = kinematics.world_transforms(canon)
        assert np.allclose(canon.root_positions[anchor, [0, 2]], 0.0, atol=1e-12)
        heading = motion.facing_headings(rot_w, pos_w, chicken_rig.facing)[anchor]
        assert abs(heading) < 1e-9
        feats = animator.stats.denormalize(apps.known_features(animator, chicken_rig, clip, tf))
        back = motion.Canonical(canon, tf, chicken_rig.facing, 30.0).to_source(
            motion.decode(feats, chicken_rig.canonical_skeleton), skeleton=chicken_rig.skeleton)
        _assert_held(apps.held_errors(back, clip, np.ones((clip.num_frames, clip.num_joints), bool)))
    # Anchored at frame 0, the frame is the training canonicalisation's.
    tf, ref = apps.clip_frame(animator, chicken_rig, clip, 0), motion.canonicalize(clip, chicken_rig.facing).transform
    assert abs(tf.yaw - ref.yaw) < 1e-12 and np.allclose(tf.translation, ref.translation)


# ----------------------------------------------------------------------------- keyframes
def test_keyframes_from_anywhere_in_a_source_land_where_they_were(animator, chicken_rig, walk):
    # Source frames far into the walk (the chicken has moved and turned) held at 0, 4 and 7.
    plan = apps.keyframe_plan(animator, chicken_rig, "walks forward", CHICKEN_BVH, [40, 61, 85],
                              to=[0, 4, 7], frames=8)
    clip, = plan.run(animator, steps=3)
    errors, = plan.errors([clip])
    _assert_held(errors)
    src_pos = kinematics.world_positions(walk)
    out_pos = kinematics.world_positions(clip)
    np.testing.assert_allclose(out_pos[[0, 4, 7]], src_pos[[40, 61, 85]], atol=1e-9 * walk.skeleton.diameter())
    # The frames between were generated, not copied.
    assert np.abs(out_pos[[1, 2, 3, 5, 6]] - src_pos[[41, 42, 43, 62, 63]]).max() > 1e-3


def test_known_values_keep_per_clip_determinism_in_mixed_batches(animator, chicken_rig):
    plain = animator.animate(chicken_rig, "jumps", seed=4, steps=3)[0]
    plan = apps.keyframe_plan(animator, chicken_rig, "walks forward", CHICKEN_BVH, [2, 5], frames=8)
    held = plan.requests[0]
    batch = animator.generate([held, Request(chicken_rig, "jumps", 4, 0, 8)], steps=3)
    # The request without known values gets an all-False mask in a known-values batch.
    np.testing.assert_allclose(batch[1].rotations, plain.rotations, atol=1e-5)
    np.testing.assert_allclose(batch[1].root_positions, plain.root_positions, atol=1e-4)
    alone = animator.generate([held], steps=3)[0]
    np.testing.assert_allclose(batch[0].rotations, alone.rotations, atol=1e-5)
    _assert_held(plan.errors([batch[0]])[0])


def test_rest_pose_keyframes(animator, chicken_rig):
    plan = apps.keyframe_plan(animator, chicken_rig, "jumps", "rest", [0, 7], frames=8)
    clip, = plan.run(animator, steps=3)
    _assert_held(plan.errors([clip])[0])
    rest = chicken_rig.skeleton.rest_positions
    pos = kinematics.world_positions(clip)
    np.testing.assert_allclose(pos[[0, 7]], np.stack([rest, rest]), atol=1e-9 * chicken_rig.skeleton.diameter())


def test_inbetween_runs_from_the_first_to_the_last_given_frame(animator, chicken_rig, walk):
    plan = apps.inbetween_plan(animator, chicken_rig, "walks forward", walk, [50, 57])
    clip, = plan.run(animator, steps=3)
    assert clip.num_frames == 8
    _assert_held(plan.errors([clip])[0])
    np.testing.assert_allclose(kinematics.world_positions(clip)[[0, 7]],
                               kinematics.world_positions(walk)[[50, 57]], atol=1e-9 * 50)


def _demo_clip_glb(tmp_path):
    """The demo GLB with one 20-frame animation (smooth random rotations, a moving root)."""
    from unimate_jax import rotations as rot

    asset = io.load_gltf(DEMO_GLB)
    skel = asset.skeleton
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 20)[:, None, None]
    aa = 0.4 * np.sin(2 * np.pi * (t + rng.random((1, skel.num_joints, 1)))) * rng.normal(size=(1, skel.num_joints, 3))
    root = skel.offsets[0] + np.stack([30 * t[:, 0, 0], 0 * t[:, 0, 0], 80 * t[:, 0, 0]], 1)
    from unimate_jax.animation import Animation

    anim = Animation(skel, rot.axis_angle_to_quat(aa), root, 30.0, name="wiggle")
    out = tmp_path / "demo_wiggle.glb"
    io.add_animation(DEMO_GLB, out, anim, name="wiggle")
    return out


def test_keyframes_from_a_glb_clip(animator, tmp_path):
    src = _demo_clip_glb(tmp_path)
    motion = io.load_gltf(src).animations[-1]
    plan = apps.keyframe_plan(animator, DEMO_GLB, "walks forward", src, [3, 12, 19], to=[0, 5, 7], frames=8)
    clip, = plan.run(animator, steps=3)
    _assert_held(plan.errors([clip])[0])
    np.testing.assert_allclose(kinematics.world_positions(clip)[[0, 5, 7]],
                               kinematics.world_positions(motion)[[3, 12, 19]], atol=1e-6)


# ----------------------------------------------------------------------------- editing
@pytest.mark.parametrize("group", ["upper_body", "lower_body"])
def test_edit_keeps_every_other_joint_exactly(animator, chicken_rig, walk, group):
    plan = apps.edit_plan(animator, chicken_rig, walk, group, "flaps its wings", start=30, frames=8)
    clip, = plan.run(animator, steps=3)
    _assert_held(plan.errors([clip])[0])
    chosen = list(joint_groups.group_joints(chicken_rig.skeleton, group))
    kept = [j for j in range(chicken_rig.num_joints) if j not in chosen]
    window = walk.rotations[30:38]
    from unimate_jax import rotations as rot

    d = rot.quat_mul(rot.quat_conj(clip.rotations), window)
    angle = 2 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
    assert angle[:, kept].max() < 1e-9
    assert angle[:, chosen].max() > 1e-3  # the selected joints were resampled
    if group == "upper_body":  # root held: the legs (all ancestors kept) stay where they were
        legs = list(joint_groups.group_joints(chicken_rig.skeleton, "legs"))
        np.testing.assert_allclose(kinematics.world_positions(clip)[:, legs],
                                   kinematics.world_positions(walk)[30:38, legs], atol=1e-9 * 50)


def test_edit_grounds_on_the_motion_it_edits_not_on_the_asset(animator, tmp_path):
    from unimate_jax.post import motion_floor, rig_ground_level

    src = io.load_gltf(_demo_clip_glb(tmp_path)).animations[-1]
    raised = src.replace(root_positions=src.root_positions + [0, 40.0, 0])  # on a box 40 units up
    rig = animator.prepare(DEMO_GLB)  # a GLB without a clip: its ground is its rest pose's floor
    plan = apps.edit_plan(animator, rig, raised, "lower_body", "walks", frames=8)
    assert not plan.mask[:, 0].any()  # the root is resampled, so grounding moves it
    assert plan.requests[0].ground == pytest.approx(rig_ground_level(rig, raised))
    clip, = plan.run(animator, steps=2)
    floor = motion_floor(kinematics.world_positions(clip))
    size = rig.skeleton.diameter()
    assert floor == pytest.approx(motion_floor(kinematics.world_positions(raised)), abs=0.02 * size)
    assert floor > 30.0  # not on the asset's rest floor (y = 0)


# ----------------------------------------------------------------------------- joint groups
def test_joint_groups_mean_the_same_on_mixamo_and_truebones_rigs():
    from unimate_jax.data import zoo

    human = zoo.make_rig("biped", np.random.default_rng(0), ["mixamo"]).skeleton
    assert human.names[0] == "mixamorig:Hips"
    names = lambda skel, g: {skel.names[j] for j in joint_groups.group_joints(skel, g)}
    upper = names(human, "upper_body")
    assert "mixamorig:Spine" in upper and "mixamorig:Head" in upper and "mixamorig:LeftHand" in upper
    assert not any("Leg" in n or "Foot" in n or n == "mixamorig:Hips" for n in upper)
    assert names(human, "left_arm") == {"mixamorig:LeftShoulder", "mixamorig:LeftArm",
                                        "mixamorig:LeftForeArm", "mixamorig:LeftHand"}
    assert names(human, "lower_body") == {"mixamorig:Hips"} | names(human, "legs")

    chicken = io.load_bvh(CHICKEN_BVH).skeleton
    upper = names(chicken, "upper_body")
    assert {"Bip01_Spine1", "Bip01_Neck", "Bip01_Head", "BN_Finger_L_01"} <= upper
    assert not any("Thigh" in n or "Toe" in n or "Tail" in n for n in upper)
    assert names(chicken, "wings") == {"BN_Finger_R_01", "BN_Finger_R_02", "BN_Finger_L_01", "BN_Finger_L_02"}
    assert names(chicken, "tail") == {"BN_Tail_01", "BN_Tail_02", "BN_Tail_03"}
    assert "Bip01_HeadNub" in names(chicken, "head")
    assert len(names(chicken, "legs")) == 2 * 12
    # Every joint is in exactly one of upper body, lower body and tail.
    for skel in (human, chicken):
        parts = [set(joint_groups.group_joints(skel, g)) for g in ("upper_body", "lower_body")]
        tail = set(joint_groups.rig_parts(skel).groups.get("tail", ()))
        assert not (parts[0] & parts[1]) and parts[0] | parts[1] | tail == set(range(skel.num_joints))

    # A Mixamo-named quadruped: the arm-named front legs are legs too.
    demo = io.load_gltf(DEMO_GLB).skeleton
    assert "mixamorig:LeftHand" in names(demo, "legs") and "mixamorig:LeftFoot" in names(demo, "legs")


@pytest.mark.parametrize("style", ["mixamo", "max_biped", "truebones", "cmu", "blender", "unreal", "maya_hik"])
def test_joint_groups_find_the_zoo_limbs_in_every_naming_style(style):
    """Each zoo rig knows its limbs; the name rules find them whatever the spelling."""
    from unimate_jax.data import zoo

    for family in zoo.FAMILIES:
        rig = zoo.make_rig(family, np.random.default_rng(3), [style])
        groups = joint_groups.rig_parts(rig.skeleton).groups
        for zoo_group, group in (("legs", "legs"), ("arms", "arms"), ("wings", "wings"),
                                 ("fins", "fins"), ("tail", "tail")):
            truth = {k for limb in rig.group(zoo_group) for k in limb.joints}
            if zoo_group == "tail" and family in ("hexapod", "spider"):
                continue  # an abdomen (its name) is torso, not tail
            assert truth <= set(groups.get(group, ())), (family, style, zoo_group)
        if family in ("biped", "quadruped", "bird"):
            assert {"upper_body", "lower_body", "head", "legs"} <= set(groups), (family, style)
        if family != "bird":
            assert "wings" not in groups, (family, style)


def test_joint_selection_by_raw_names_subtrees_and_missing_groups():
    from unimate_jax.data import zoo

    chicken = io.load_bvh(CHICKEN_BVH).skeleton
    idx = joint_groups.resolve_joints(chicken, "bip01_neck2+,BN_Tail_03")
    assert [chicken.names[j] for j in idx] == ["BN_Tail_03", "Bip01_Neck2", "Bip01_Head",
                                                "BN_Mouth_01", "Bip01_HeadNub"]
    with pytest.raises(joint_groups.JointGroupError, match="no joint is named 'Wingtip'.*groups on this rig"):
        joint_groups.resolve_joints(chicken, "Wingtip")
    human = zoo.make_rig("biped", np.random.default_rng(0), ["mixamo"]).skeleton
    with pytest.raises(joint_groups.JointGroupError, match="no 'wings' joints"):
        joint_groups.resolve_joints(human, "wings")
    snake = zoo.make_rig("snake", np.random.default_rng(0), ["truebones"]).skeleton
    with pytest.raises(joint_groups.JointGroupError, match="no 'upper_body' joints"):
        joint_groups.group_joints(snake, "upper_body")
    with pytest.raises(joint_groups.JointGroupError, match="unknown joint group"):
        joint_groups.group_joints(snake, "flippers")


# ----------------------------------------------------------------------------- expansion
def test_chain_holds_each_overlap_and_reports_the_joins(animator, chicken_rig):
    prompts = ["walks forward", "turns left", "jumps"]
    segs = apps.expansion.chain_segments(animator, chicken_rig, prompts, frames=8, overlap=2, steps=3)
    assert len(segs) == 1 and len(segs[0]) == 3
    size = chicken_rig.skeleton.diameter()
    for prev, nxt in zip(segs[0], segs[0][1:]):  # overlap: the previous segment's last 2 frames
        np.testing.assert_allclose(kinematics.world_positions(nxt)[:2],
                                   kinematics.world_positions(prev)[6:], atol=1e-9 * size)
    long, = apps.chain(animator, chicken_rig, prompts, frames=8, overlap=2, steps=3)
    assert long.num_frames == 8 + 6 + 6 and long.name == "walks forward -> turns left -> jumps"
    np.testing.assert_allclose(long.rotations[8:14], segs[0][1].rotations[2:], atol=1e-12)
    joins = apps.join_frames(3, 8, 2)
    assert joins == [8, 14]
    report = apps.join_report(long, joins)
    assert len(report["jumps"]) == 2 and report["median"] > 0
    assert all(np.isfinite(r) for r in report["ratios"])


def test_blend_join_eases_a_step_away_and_leaves_held_frames_alone(walk):
    from unimate_jax import rotations as rot

    seg = walk.replace(rotations=walk.rotations[:20], root_positions=walk.root_positions[:20])
    step = rot.axis_angle_to_quat(np.full((seg.num_joints, 3), 0.2))
    q = seg.rotations.copy()
    q[6:] = rot.quat_mul(step[None], q[6:])  # a pose snap at frame 6, as after a join
    snapped = seg.replace(rotations=q, root_positions=seg.root_positions + (np.arange(20) >= 6)[:, None] * 5.0)
    out = apps.expansion.blend_join(snapped, 6, 8)
    assert np.array_equal(out.rotations[:6], snapped.rotations[:6])
    assert np.array_equal(out.rotations[14:], snapped.rotations[14:])
    np.testing.assert_allclose(out.root_positions[6], 2 * seg.root_positions[5] - seg.root_positions[4])
    before = apps.join_report(snapped, [6])["jumps"][0]
    after = apps.join_report(out, [6])["jumps"][0]
    assert after < 0.3 * before
    assert apps.expansion.blend_join(snapped, 6, 0) is snapped


# ----------------------------------------------------------------------------- transfer
def test_transfer_is_one_sampler_call_per_joint_bucket(animator, monkeypatch, tmp_path):
    from unimate_jax.data import zoo

    human = zoo.make_rig("biped", np.random.default_rng(1), ["mixamo"]).skeleton
    rigs = [animator.prepare(a) for a in (CHICKEN_BVH, DEMO_GLB, human)]
    assert rigs[1].bucket == rigs[2].bucket != rigs[0].bucket
    calls = []
    run = animator.family.sample
    monkeypatch.setattr(animator.family, "sample",
                        lambda reqs, text, t, *a: calls.append((len(reqs), t, reqs[0].rig.bucket, 12))
                        or run(reqs, text, t, *a))
    per_rig = apps.transfer(animator, rigs, apps.caption_of(CHICKEN_BVH), frames=8, steps=2)
    assert sorted(calls) == [(1, 8, 64, 12), (2, 8, 32, 12)]
    assert [len(c) for c in per_rig] == [1, 1, 1]
    assert [c[0].num_joints for c in per_rig] == [41, 28, human.num_joints]
    out = apps.side_by_side(tmp_path / "side.gif", [c[0] for c in per_rig],
                            [io.load(CHICKEN_BVH), io.load_gltf(DEMO_GLB), None], ["chicken", "fox", "human"])
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 8 and im.size == (3 * 320, 320)


def test_caption_of_reads_the_caption_file_next_to_the_motion(tmp_path):
    assert apps.caption_of(CHICKEN_BVH) == "A chicken walks forward."
    lone = tmp_path / "lone.bvh"
    lone.write_text(CHICKEN_BVH.read_text())
    with pytest.raises(apps.ApplicationError, match="no caption"):
        apps.caption_of(lone)


# ----------------------------------------------------------------------------- bad input
def test_bad_inputs_are_application_errors(animator, chicken_rig, tmp_path):
    from unimate_jax.family.request import AnimateError

    with pytest.raises(apps.ApplicationError, match="outside the 8-frame clip"):
        apps.keyframe_plan(animator, chicken_rig, "walks", CHICKEN_BVH, [0, 30])
    with pytest.raises(apps.ApplicationError, match="outside the source motion's 90 frames"):
        apps.keyframe_plan(animator, chicken_rig, "walks", CHICKEN_BVH, [95], to=[3])
    with pytest.raises(apps.ApplicationError, match="another rig: it has 28 joints, the asset 41"):
        apps.keyframe_plan(animator, chicken_rig, "walks", _demo_clip_glb(tmp_path), [0])
    with pytest.raises(apps.ApplicationError, match="no prompt"):
        apps.chain(animator, chicken_rig, [], frames=8)
    with pytest.raises(apps.ApplicationError, match="no prompt"):
        apps.keyframe_plan(animator, chicken_rig, [], "rest", [0])
    with pytest.raises(AnimateError, match="empty prompt"):
        apps.chain(animator, chicken_rig, ["walks", " "], frames=8)
    with pytest.raises(apps.ApplicationError, match="overlap must be in"):
        apps.chain(animator, chicken_rig, ["walks"], frames=8, overlap=8)
    with pytest.raises(apps.ApplicationError, match="blend must be in"):
        apps.chain(animator, chicken_rig, ["walks"], frames=8, overlap=2, blend=7)
    with pytest.raises(joint_groups.JointGroupError, match="no 'fins' joints"):
        apps.edit_plan(animator, chicken_rig, CHICKEN_BVH, "fins", "swims", frames=8)
    with pytest.raises(apps.ApplicationError, match="run past"):
        apps.edit_plan(animator, chicken_rig, CHICKEN_BVH, "head", "pecks", start=85, frames=8)
    assert apps.parse_frames("0:3,7,5") == (0, 1, 2, 5, 7)
    for text in ("a", "3:1", ""):
        with pytest.raises(apps.ApplicationError):
            apps.parse_frames(text)


# ----------------------------------------------------------------------------- long clips (windows)
def test_window_starts_cover_the_clip_with_equal_windows_and_at_least_the_overlap():
    from unimate_jax.applications.windows import window_starts

    assert window_starts(60, 60) == [0] and window_starts(40, 60) == [0]
    assert window_starts(180, 60) == [0, 40, 80, 120]  # 4 windows of 60, 20-frame overlaps
    assert window_starts(110, 60) == [0, 50]  # exactly the chain's layout: 60 + (60 - 10)
    for n, t, k in [(455, 60, 10), (90, 8, 2), (61, 60, 10), (200, 8, 1)]:
        s = window_starts(n, t, k)
        assert s[0] == 0 and s[-1] == n - t and all(a + t - b >= k for a, b in zip(s, s[1:]))
        assert len(s) == 1 + -(-(n - t) // (t - k))  # no more windows than needed
    with pytest.raises(apps.ApplicationError, match="overlap must be in"):
        window_starts(100, 8, 8)


def test_ground_ramp_grounds_free_runs_and_keeps_held_frames():
    from unimate_jax.data import zoo
    from unimate_jax.post import clamp_to_ground, motion_floor

    rig = zoo.make_rig("biped", np.random.default_rng(0))
    clip = zoo.make_clip(rig, "walk", np.random.default_rng(1), frames=40).animation
    h = rig.height
    held = np.zeros(40, bool)
    held[:3] = held[39] = True  # an overlap at the start and a keyframe at the end
    lifted = clip.root_positions + (~held)[:, None] * [0, 0.4 * h, 0]  # the free frames float
    floating = clip.replace(root_positions=lifted)
    old, _ = clamp_to_ground(floating, 0.0, hold_root=held)  # ramp 0: not shifted at all
    new, lift = clamp_to_ground(floating, 0.0, hold_root=held, ramp=10)
    np.testing.assert_array_equal(new.root_positions[held], floating.root_positions[held])
    np.testing.assert_array_equal(new.rotations, floating.rotations)
    low = lambda c: kinematics.world_positions(c)[..., 1].min(axis=1)
    assert np.median(low(old)[~held]) > 0.35 * h  # before: hovering between the held frames
    assert abs(motion_floor(kinematics.world_positions(new)[13:29])) < 0.02 * h  # now on the ground
    assert low(new).min() >= -1e-9
    assert np.abs(np.diff(lift)).max() < 0.1 * h  # eased in over the ramp, not a 0.4 h step


def _seams_within_bar(clip, plan):
    """The expansion's join measure at every window seam: the seams together no rougher than
    the clip's median frame (`JOIN_BAR`) and no seam rougher than the roughest frame the model
    makes away from the seams (the tiny random model's frames are jittery noise, so a single
    seam is compared with the clip's own spread; docs/applications.md has the default model)."""
    report = apps.join_report(clip, plan.joins)
    pos = kinematics.world_positions(clip)
    change = np.linalg.norm(np.diff(pos, 2, axis=0), axis=-1).mean(axis=-1)  # c_t at t = 1 ..
    seam = {t for b in plan.joins for t in (b - 1, b)}
    elsewhere = max(change[t - 1] for t in range(1, len(change) + 1) if t not in seam)
    assert np.median(report["ratios"]) <= apps.JOIN_BAR, report["ratios"]
    assert max(report["jumps"]) <= elsewhere, (report["jumps"], elsewhere)


def test_a_long_edit_runs_in_windows_keeps_the_other_joints_exactly_and_joins_seamlessly(
        animator, chicken_rig, walk):
    # The whole 90-frame walk with the tiny model's 8-frame window: 15 overlapping windows.
    plan = apps.edit_plan(animator, chicken_rig, walk, "upper_body", "flaps its wings",
                          overlap=2, blend=4)
    assert plan.frames == 90 and len(plan.starts) == 15 and plan.window == 8
    clip, = plan.run(animator, steps=2)
    assert clip.num_frames == 90
    _assert_held(plan.errors([clip])[0])  # every kept joint in every window, to float64 rounding
    legs = list(joint_groups.group_joints(chicken_rig.skeleton, "legs"))
    np.testing.assert_allclose(kinematics.world_positions(clip)[:, legs],
                               kinematics.world_positions(walk)[:, legs], atol=1e-9 * 50)
    _seams_within_bar(clip, plan)
    # Later windows were generated (not copied from the source, not the first window repeated).
    chosen = list(joint_groups.group_joints(chicken_rig.skeleton, "upper_body"))
    assert np.abs(clip.rotations[60:, chosen] - walk.rotations[60:, chosen]).max() > 1e-3


def test_a_long_inbetween_holds_its_keyframes_in_every_window(animator, chicken_rig, walk):
    plan = apps.inbetween_plan(animator, chicken_rig, "walks forward", walk, [0, 40, 89],
                               overlap=2, blend=4)
    clip, = plan.run(animator, steps=2)
    assert clip.num_frames == 90 and len(plan.starts) > 1
    _assert_held(plan.errors([clip])[0])
    np.testing.assert_allclose(kinematics.world_positions(clip)[[0, 40, 89]],
                               kinematics.world_positions(walk)[[0, 40, 89]], atol=1e-9 * 50)
    _seams_within_bar(clip, plan)
    # Generated frames stand on the source walk's floor or above, seam blends included.
    from unimate_jax.post import motion_floor

    free = np.ones(90, bool)
    free[[0, 40, 89]] = False
    low = kinematics.world_positions(clip)[..., 1].min(axis=1)
    assert low[free].min() >= motion_floor(kinematics.world_positions(walk)) - 1e-9 * 50
    single = apps.inbetween_plan(animator, chicken_rig, "walks", walk, [0, 20], single_window=True)
    assert single.starts == (0,) and single.requests[0].frames == 21
    with pytest.raises(AnimateError, match="frames must be in"):
        apps.inbetween_plan(animator, chicken_rig, "walks", walk, [0, 89], single_window=True)


def test_blend_join_leaves_held_entries_exact(walk):
    from unimate_jax import rotations as rot

    seg = walk.replace(rotations=walk.rotations[:20].copy(), root_positions=walk.root_positions[:20])
    q = seg.rotations.copy()
    q[6:] = rot.quat_mul(rot.axis_angle_to_quat(np.full((seg.num_joints, 3), 0.2))[None], q[6:])
    snapped = seg.replace(rotations=q)
    hold = np.zeros((20, seg.num_joints), bool)
    hold[:, :5] = True  # root and four more joints held throughout
    out = apps.expansion.blend_join(snapped, 6, 8, hold=hold)
    np.testing.assert_array_equal(out.rotations[:, :5], snapped.rotations[:, :5])
    np.testing.assert_array_equal(out.root_positions, snapped.root_positions)
    assert np.abs(out.rotations[6:14, 5:] - snapped.rotations[6:14, 5:]).max() > 1e-3
