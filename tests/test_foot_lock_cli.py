"""Foot locking wired into generation: `Animator(foot_lock=True)` and `--foot-lock` on every
generating command (tiny random model; mechanics, not quality)."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from conftest import CHICKEN_BVH, DEMO_GLB
from unimate_jax import contact, io, kinematics, motion, names
from unimate_jax.cli import main
from unimate_jax.family.decode import decode_clip
from unimate_jax.family.request import Request


@pytest.fixture
def locking(animator):
    """The session's tiny animator with foot locking on (compiled samplers shared)."""
    animator.foot_lock = True
    yield animator
    animator.foot_lock = False


@pytest.fixture(scope="module")
def sliding():
    """test_foot_lock's sliding biped (a creep and a jitter between two hops), 100 frames."""
    from test_foot_lock import _sliding_biped

    return _sliding_biped()[0]


def _decode(animator, clip, lock: bool, known_mask=None):
    """Decodes the normalised features of `clip` as if the sampler had returned them."""
    rig = animator.prepare(clip.skeleton)
    x = np.asarray(animator.stats.normalize(motion.encode(clip, rig.facing)), np.float32)
    known = None if known_mask is None else x.astype(np.float64)
    req = Request(rig, "walks", 0, 0, clip.num_frames, known, known_mask)
    return decode_clip(x, req, animator.stats, root_trajectory=animator.root_trajectory,
                       ground_clamp=animator.ground_clamp, foot_lock=lock)


def _named_feet(clip):
    """The contact joints the standardised names alone give (the chicken: its 8 toe ends)."""
    return contact.contact_joints(names.standardize(clip.skeleton.names), clip.skeleton.parents)


def _bone_lengths(clip):
    pos = kinematics.world_positions(clip)
    return np.linalg.norm(pos[:, 1:] - pos[:, clip.skeleton.parents[1:]], axis=-1)


def test_decode_locks_feet_keeps_bones_and_lowers_skating(animator, sliding):
    plain, none = _decode(animator, sliding, False)
    locked, report = _decode(animator, sliding, True)
    assert none is None and report is not None and report.segments >= 2
    assert report.after.skate <= report.before.skate and report.after.slide < report.before.slide
    assert report.before.skate > 0.1 and report.after.skate < 0.5 * report.before.skate
    bones = np.broadcast_to(sliding.skeleton.bone_lengths[1:], (sliding.num_frames, sliding.num_joints - 1))
    np.testing.assert_allclose(_bone_lengths(locked), bones, atol=1e-9 * sliding.skeleton.diameter())
    np.testing.assert_array_equal(locked.root_positions, plain.root_positions)
    changed = report.infos[0].changed_frames
    np.testing.assert_array_equal(locked.rotations[~changed], plain.rotations[~changed])
    assert "segments, skate " in report.summary()


def test_decode_leaves_held_entries_exact(animator, sliding):
    """Keyframes inside a contact segment and a leg held for the whole clip stay bit-identical;
    the other foot is still locked around them."""
    from unimate_jax.contact import contact_joints
    from unimate_jax.names import standardize

    skel = sliding.skeleton
    t, j = sliding.num_frames, skel.num_joints
    toes = contact_joints(standardize(skel.names), skel.parents)
    leg = [toes[1]]
    while skel.parents[leg[-1]] != 0:
        leg.append(int(skel.parents[leg[-1]]))
    mask = np.zeros((t, j), bool)
    mask[[25, 40, 80]] = True  # whole-frame keyframes inside the creep and the jitter
    mask[:, leg] = True  # one leg held throughout (an edit of everything else)
    plain, _ = _decode(animator, sliding, False, mask)
    locked, report = _decode(animator, sliding, True, mask)
    np.testing.assert_array_equal(locked.rotations[mask], plain.rotations[mask])
    np.testing.assert_array_equal(locked.root_positions, plain.root_positions)
    info = report.infos[0]
    assert {s.joint for s in info.segments} == {toes[0]}  # the held leg is never locked
    w = info.weights[:, info.contact_joints.index(toes[0])]
    assert w[[25, 40, 80]].max() == 0.0 and w[[24, 26]] == pytest.approx([1 / 6, 1 / 6])
    assert report.after.skate <= report.before.skate
    assert np.abs(locked.rotations - plain.rotations).max() > 1e-3  # it did lock the free foot


def test_decode_without_contact_joints_is_unchanged(animator):
    from unimate_jax.data import zoo

    rig = zoo.make_rig("snake", np.random.default_rng(0))
    clip = zoo.make_clip(rig, "slither", np.random.default_rng(1), frames=8).animation
    plain, _ = _decode(animator, clip, False)
    locked, report = _decode(animator, clip, True)
    np.testing.assert_array_equal(locked.rotations, plain.rotations)
    np.testing.assert_array_equal(locked.root_positions, plain.root_positions)
    assert report.before is None and "no contact joints" in report.reason
    assert report.summary().startswith("nothing to lock: no contact joints")


def test_generate_records_a_report_per_clip(locking):
    clips = locking.animate(CHICKEN_BVH, ["walks forward", "jumps"], steps=2)
    assert len(locking.last_foot_lock) == 2 and "foot_lock" in locking.timings
    for clip, report in zip(clips, locking.last_foot_lock):
        # the chicken's eight toe ends (named feet) are always contacts; finding feet by topology
        # and motion may add a joint that the random model's clip plants (a wing tip)
        assert set(_named_feet(clip)) <= set(report.contact_joints) and len(_named_feet(clip)) == 8
        assert not report.after.skate > report.before.skate
        np.testing.assert_allclose(_bone_lengths(clip), np.broadcast_to(
            clip.skeleton.bone_lengths[1:], (clip.num_frames, clip.num_joints - 1)), atol=1e-9 * 50)
    locking.foot_lock = False
    locking.animate(CHICKEN_BVH, "walks forward", steps=2)
    assert locking.last_foot_lock == [] and "foot_lock" not in locking.timings


# ----------------------------------------------------------------------------- command line
def run(capsys, *args):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def snake_bvh(tmp_path_factory):
    """A rig without contact joints (a zoo snake, rest pose)."""
    from unimate_jax.animation import Animation
    from unimate_jax.data import zoo

    skel = zoo.make_rig("snake", np.random.default_rng(0)).skeleton
    q = np.zeros((2, skel.num_joints, 4))
    q[..., 0] = 1.0
    path = tmp_path_factory.mktemp("snake") / "snake.bvh"
    io.save_bvh(path, Animation(skel, q, np.repeat(skel.offsets[:1], 2, 0), 30.0))
    return path


def _lines(stdout, prefix="foot lock "):
    return [line for line in stdout.splitlines() if line.startswith(prefix)]


def _contacts(line: str) -> int:
    """N of a report line `foot lock NAME: N contact joints, ...`."""
    found = re.search(r": (\d+) contact joints", line)
    assert found, line
    return int(found.group(1))


def _common(tiny_model):
    return ("--checkpoint", tiny_model, "--steps", 2, "--foot-lock")


def test_animate_foot_lock_chain_and_keyframes(capsys, tiny_model, tmp_path, snake_bvh):
    out = tmp_path / "chain.bvh"
    rc, stdout, err = run(capsys, "animate", "--asset", CHICKEN_BVH, "--prompt", "walks forward",
                          "--prompt", "jumps", "--chain", "--overlap", 2, "--frames", 8, "--samples", 2,
                          "--out", out, *_common(tiny_model))
    assert rc == 0, err
    lines = _lines(stdout)
    assert [l.split(":")[0] for l in lines] == ["foot lock chain_0.bvh", "foot lock chain_1.bvh"]
    assert all(_contacts(l) >= 8 for l in lines) and "foot lock " in stdout.split("time: ")[1]
    out = tmp_path / "keys.glb"
    rc, stdout, err = run(capsys, "animate", "--asset", DEMO_GLB, "--prompt", "jumps", "--out", out,
                          "--frames", 8, "--keyframes-from", "rest", "--at", "0,7", *_common(tiny_model))
    assert rc == 0, err
    # the names give the two feet that say "foot"; topology and motion may find the other two
    assert len(_lines(stdout)) == 1 and _contacts(_lines(stdout)[0]) >= 2
    asset = io.load_gltf(out)
    pos, rest = kinematics.world_positions(asset.animations[-1]), asset.skeleton.rest_positions
    np.testing.assert_allclose(pos[[0, 7]], np.stack([rest, rest]), atol=1e-4 * asset.skeleton.diameter())
    # A rig without feet: one note (not one per clip), no error.
    rc, stdout, err = run(capsys, "animate", "--asset", snake_bvh, "--prompt", "slithers", "--samples", 2,
                          "--frames", 8, "--out", tmp_path / "snake.bvh", *_common(tiny_model))
    assert rc == 0, err
    notes = [l for l in err.splitlines() if l.startswith("note: --foot-lock")]
    assert len(notes) == 1 and "no contact joints" in notes[0] and not _lines(stdout)


def test_sample_foot_lock(capsys, tiny_model, tmp_path, snake_bvh):
    pairs = tmp_path / "pairs.jsonl"
    pairs.write_text("\n".join(json.dumps(r) for r in [
        {"asset": str(CHICKEN_BVH), "prompt": "walks forward", "frames": 8},
        {"asset": str(snake_bvh), "prompt": "slithers", "frames": 8}]))
    rc, stdout, err = run(capsys, "sample", "--pairs", pairs, "--out", tmp_path / "s", *_common(tiny_model))
    assert rc == 0, err
    assert len(_lines(stdout)) == 1 and _lines(stdout)[0].startswith("foot lock 00000_Chicken_Walk.bvh: ")
    assert _contacts(_lines(stdout)[0]) >= 8
    assert "foot lock: 1 clips with contact joints" in stdout and "note: --foot-lock snake.bvh" in err


def test_applications_foot_lock(capsys, tiny_model, tmp_path, snake_bvh):
    out = tmp_path / "between.bvh"
    rc, stdout, err = run(capsys, "inbetween", "--asset", CHICKEN_BVH, "--from", CHICKEN_BVH, "--at", "5,12",
                          "--prompt", "turns left", "--out", out, *_common(tiny_model))
    assert rc == 0, err
    assert len(_lines(stdout)) == 1
    walk = io.load_bvh(CHICKEN_BVH).replace(local_translations=None)
    got = kinematics.world_positions(io.load_bvh(out).replace(local_translations=None))
    np.testing.assert_allclose(got[[0, 7]], kinematics.world_positions(walk)[[5, 12]], atol=1e-5 * 50)

    out = tmp_path / "edit.bvh"
    rc, stdout, err = run(capsys, "edit", "--asset", CHICKEN_BVH, "--motion", CHICKEN_BVH, "--joints",
                          "lower_body", "--prompt", "hops", "--start", 20, "--frames", 8, "--out", out,
                          *_common(tiny_model))
    assert rc == 0, err
    assert "held: " in stdout and len(_lines(stdout)) == 1

    rc, stdout, err = run(capsys, "transfer", "--prompt", "walks forward", "--assets", DEMO_GLB, snake_bvh,
                          "--out", tmp_path / "t", "--frames", 8, "--no-preview", *_common(tiny_model))
    assert rc == 0, err
    assert [l.split(":")[0] for l in _lines(stdout)] == ["foot lock demo_quadruped.glb"]
    assert "note: --foot-lock snake.bvh: nothing to lock" in err
