"""`unimate_jax.inference` (Animator, model file) on a tiny random model (mechanics, not quality).

Quality of the shipped model is tested in test_default_model.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from unimate_jax.inference import model_file
from unimate_jax.family.paper import clip_noise
from unimate_jax.inference.animator import Animator
from unimate_jax.family.request import AnimateError, Request

from conftest import CHICKEN_BVH as CHICKEN
from conftest import make_tiny_model_file


# ----------------------------------------------------------------------------- model file
def test_model_file_round_trip(tiny_model, tmp_path):
    mf = model_file.load(tiny_model)
    copy = tmp_path / "copy.npz"
    model_file.save(copy, mf.params, mf.stats, mf.config, mf.fingerprint, step=7, source="copy")
    back = model_file.load(copy)
    assert back.step == 7 and back.param_count == mf.param_count > 0
    flat_a = model_file._flatten(mf.params)
    flat_b = model_file._flatten(back.params)
    assert flat_a.keys() == flat_b.keys()
    assert all(np.array_equal(flat_a[k], flat_b[k]) for k in flat_a)
    assert back.config.model.joint_buckets == mf.config.model.joint_buckets  # tuples survive JSON
    assert np.array_equal(back.stats.root_std, mf.stats.root_std)


def test_model_file_refuses_foreign_and_damaged_files(tiny_model, tmp_path):
    with pytest.raises(model_file.ModelFileError, match="not found"):
        model_file.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(model_file.ModelFileError, match="not a unimate model file"):
        model_file.load(junk)
    mf = model_file.load(tiny_model)
    # A param of the wrong shape: the tree no longer matches the config.
    params = {**mf.params}
    first = sorted(params)[0]
    leaf = params[first]
    while isinstance(leaf, dict):
        key = sorted(leaf)[0]
        leaf[key] = leaf[key] if isinstance(leaf[key], dict) else np.zeros((3, 3), np.float32)
        leaf = leaf[key]
    bad = tmp_path / "bad.npz"
    model_file.save(bad, params, mf.stats, mf.config, mf.fingerprint, step=0, source="bad")
    with pytest.raises(model_file.ModelFileError, match="do not match"):
        model_file.load(bad)


def test_workdir_without_checkpoints_is_refused(tmp_path):
    from unimate_jax.train.export import from_workdir, resolve

    with pytest.raises(model_file.ModelFileError, match="not a training workdir"):
        resolve(tmp_path)
    with pytest.raises(model_file.ModelFileError, match="not a training workdir"):
        from_workdir(tmp_path)
    # The inference layer opens model files only; a folder names the trainer's reader.
    with pytest.raises(model_file.ModelFileError, match="train.export.from_workdir"):
        Animator.load(tmp_path)


# ----------------------------------------------------------------------------- animator
def test_a_model_of_the_hashing_text_encoder_animates(tmp_path):
    """data.text_encoder="hashing" (docs/training.md): prompts are checked and embedded by the
    hashing encoder itself, which has no tokenizer behind it."""
    path = make_tiny_model_file(tmp_path / "hashing.npz", sets=["data.text_encoder='hashing'"])
    animator = Animator.load(path)
    assert animator.model_file.config.data.text_encoder == "hashing"
    a, b = animator.animate(CHICKEN, ["walks forward", "jumps up high"], steps=2)
    assert a.num_frames == 8 and np.isfinite(a.rotations).all()
    assert not np.allclose(a.rotations, b.rotations)  # the prompt reaches the model
    with pytest.raises(AnimateError, match="the prompt has 40 tokens; the model reads at most 32"):
        animator.animate(CHICKEN, "walk " * 40, steps=1)


def test_clip_noise_depends_on_seed_and_sample_only():
    a = clip_noise(3, 1, 8, 5, 16)
    b = clip_noise(3, 1, 8, 5, 32)
    assert np.array_equal(a[:, :5], b[:, :5]) and not a[:, 5:].any()
    assert not np.array_equal(a, clip_noise(3, 2, 8, 5, 16))
    assert not np.array_equal(a, clip_noise(4, 1, 8, 5, 16))


def test_animate_returns_clips_in_the_source_frame(animator):
    from unimate_jax import io

    src = io.load_bvh(CHICKEN)
    clips = animator.animate(CHICKEN, ["walks forward", "jumps"], samples=2, steps=3)
    assert len(clips) == 4
    for c in clips:
        assert c.num_frames == 8 and c.skeleton.names == src.skeleton.names
        np.testing.assert_allclose(c.skeleton.offsets, src.skeleton.offsets)
        assert np.isfinite(c.rotations).all() and c.fps == 30.0
    # Different samples and different prompts give different clips.
    assert not np.allclose(clips[0].rotations, clips[1].rotations)
    assert not np.allclose(clips[0].rotations, clips[2].rotations)
    assert set(animator.timings) >= {"rig", "text", "compile", "sample", "decode"}


def test_same_seed_same_clip_and_batching_does_not_change_a_clip(animator):
    rig = animator.prepare(CHICKEN)
    alone = animator.animate(rig, "walks forward", seed=5, steps=3)[0]
    again = animator.animate(rig, "walks forward", seed=5, steps=3)[0]
    assert np.array_equal(alone.rotations, again.rotations)
    # The same clip inside a batch with other prompts and samples, and other rigs.
    from unimate_jax.skeleton import Skeleton

    small = Skeleton.from_parents([-1, 0, 1, 1], [[0, 1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]],
                                  ["Hips", "Spine", "LeftArm", "RightArm"])[0]
    reqs = [Request(animator.prepare(small), "jumps", 5, 0, 8), Request(rig, "jumps", 5, 1, 8),
            Request(rig, "walks forward", 5, 0, 8)]
    batch = animator.generate(reqs, steps=3)
    np.testing.assert_allclose(batch[2].rotations, alone.rotations, atol=1e-5)
    np.testing.assert_allclose(batch[2].root_positions, alone.root_positions, atol=1e-4)
    assert batch[0].num_joints == 4
    # Chunks of batch_size 4: five requests run as one chunk of 4 and a last one of 1, padded to
    # the next power of two (1), not to 4; the clip is the same in every chunking.
    five = [Request(rig, "walks forward", 5, k, 8) for k in (1, 2, 3, 4)] + [reqs[2]]
    before = animator.compiled_shapes()
    chunked = animator.generate(five, steps=3, batch_size=4)
    assert {k[0][0] for k in animator.compiled_shapes() - before} <= {1, 4}
    assert any(k[0][0] == 1 and k[2] == 3 for k in animator.compiled_shapes())
    np.testing.assert_allclose(chunked[4].rotations, alone.rotations, atol=1e-5)


def test_bfloat16_precision_samples_nearly_the_same_clip(animator, tiny_model):
    bf16 = Animator.load(tiny_model, precision="bfloat16")
    assert bf16.config.model.dtype == "bfloat16" and animator.config.model.dtype == "float32"
    a = animator.animate(CHICKEN, "walks forward", seed=5, steps=3)[0]
    b = bf16.animate(CHICKEN, "walks forward", seed=5, steps=3)[0]
    assert b.rotations.dtype == a.rotations.dtype and np.isfinite(b.rotations).all()
    diff = np.abs(b.rotations - a.rotations)
    assert 0 < diff.max() < 0.1 and diff.mean() < 0.01  # bf16 rounding, not another clip
    with pytest.raises(AnimateError, match="precision 'fp8'"):
        Animator.load(tiny_model, precision="fp8")


def test_root_trajectory_defaults_to_fused_and_changes_only_the_root(animator, tiny_model):
    assert animator.root_trajectory == "fused"
    by_position = Animator.load(tiny_model, root_trajectory="position", ground_clamp=False)
    fused = Animator.load(tiny_model, ground_clamp=False)
    a = by_position.animate(CHICKEN, "walks forward", seed=5, steps=3)[0]
    b = fused.animate(CHICKEN, "walks forward", seed=5, steps=3)[0]
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert not np.allclose(a.root_positions, b.root_positions)  # the tiny model's root jitters
    second = lambda r: np.abs(np.diff(r, 2, axis=0)).mean()
    assert second(b.root_positions) < second(a.root_positions)  # fused: smoother
    with pytest.raises(AnimateError, match="root trajectory 'spline'"):
        Animator.load(tiny_model, root_trajectory="spline")


def test_decode_inverts_the_training_canonicalisation(animator):
    """Features of a real clip, normalised as the loader does, come back as that clip."""
    from unimate_jax import kinematics, motion
    from unimate_jax.data import zoo

    rig_src = zoo.make_rig("quadruped", np.random.default_rng(3), ["unreal"])
    clip = zoo.make_clip(rig_src, "walk", np.random.default_rng(4), frames=8).animation
    rig = animator.prepare(clip.skeleton)
    feats = motion.encode(clip, rig.facing)
    x = animator.stats.normalize(feats)
    back, report = animator.decode(np.asarray(x, np.float32), Request(rig, "walks", 0, 0, 8))
    assert report is None  # foot locking is off
    np.testing.assert_allclose(kinematics.world_positions(back), kinematics.world_positions(clip),
                               atol=1e-3 * rig_src.size)


@pytest.mark.parametrize("prompt, match", [("", "empty prompt"), ("   ", "empty prompt"),
                                           ("walk " * 40, "at most 32")])
def test_bad_prompts(animator, prompt, match):
    with pytest.raises(AnimateError, match=match):
        animator.animate(CHICKEN, prompt, steps=1)


def test_bad_requests(animator):
    from unimate_jax.skeleton import Skeleton

    with pytest.raises(AnimateError, match="frames must be in"):
        animator.animate(CHICKEN, "walks", frames=1, steps=1)
    with pytest.raises(AnimateError, match="samples must be"):
        animator.animate(CHICKEN, "walks", samples=0)
    chain = Skeleton.from_parents([-1] + list(range(199)), np.tile([0.0, 1.0, 0.0], (200, 1)),
                                  [f"b{i}" for i in range(200)])[0]
    with pytest.raises(AnimateError, match="200 joints; this model supports at most 128"):
        animator.prepare(chain)
