"""The text-consistency judge: prompt -> action rules, topology-agnostic features, the classifier."""
from pathlib import Path

import numpy as np
import pytest

from unimate_jax.metrics import text_consistency as tc


# ------------------------------------------------------------------------------ prompts -> actions
def test_every_zoo_caption_maps_to_its_clips_action():
    from unimate_jax.data import zoo

    for family in zoo.FAMILIES:
        for motion in zoo.FAMILY_MOTIONS[family]:
            for k in range(6):  # the subjects rotate and jump/flap/rotate_base captions have variants
                rng = np.random.default_rng([11, k])
                clip = zoo.make_clip(zoo.make_rig(family, rng), motion, rng, 8)
                action = tc.zoo_action(motion, clip.captions)
                assert action in tc.ACTIONS
                for caption in clip.captions:
                    assert tc.prompt_action(caption) == action, (family, motion, caption)


@pytest.mark.parametrize("prompt, action", [
    ("A fox pounces forward.", "jump"),
    ("A leopard gets up from lying down.", None),  # the reverse of lie_down, not lie_down
    ("A reindeer falls backward and lies on its side.", "lie_down"),
    ("A shark swims to the left.", "turn_left"),
    ("A shark swims forward and turns around.", "swim"),
    ("A swimming fish turns to the right.", "turn_right"),  # 'swimming' is the subject here
    ("A shark thrashes in place with its jaws open.", None),
    ("A dog stands in place and wags its tail.", "wag_tail"),
    ("A robot arm swivels to the left.", "turn_left"),
    ("A lamp turns counter-clockwise.", "turn_left"),
    ("A lamp turns clockwise.", "turn_right"),
    ("A raptor roars while standing still.", "stand_still"),
    ("A crab eats.", None),
    ("dances", None),
])
def test_prompt_action_rules(prompt, action):
    assert tc.prompt_action(prompt) == action


def test_truebones_prompts_map_where_the_zoo_has_the_action():
    from unimate_jax.eval.configs import truebones

    config = truebones.get_config()
    actions = [tc.prompt_action(p) for s in config.skeletons.values() for p in s.prompts]
    assert len(actions) == 58
    assert sum(a is None for a in actions) == 15  # eats, preens, strafes, bites left/right, ...


# ------------------------------------------------------------------------------ features
def test_features_read_positions_only_and_ignore_joint_order_and_count():
    rng = np.random.default_rng(0)
    t = np.arange(40) / 30.0
    base = rng.normal(size=(1, 6, 3)) * 0.1
    pos = base + np.stack([np.zeros_like(t), 0.05 * np.sin(4 * t), 0.3 * t], -1)[:, None]  # walks +z
    f = tc.clip_features(pos)
    assert np.allclose(f, tc.clip_features(pos[:, ::-1]))  # joints relabelled
    assert np.allclose(f, tc.clip_features(np.concatenate([pos, pos], 1)), atol=1e-9)  # duplicated joints
    i = tc.FEATURE_NAMES.index
    assert f[i("fwd_speed")] == pytest.approx(0.3, rel=1e-6) and abs(f[i("yaw")]) < 1e-9


def test_yaw_feature_is_counter_clockwise_positive():
    t = np.linspace(0, 1, 30)
    ring = np.array([[1.0, 0, 0], [0, 0, 1.0], [-1.0, 0, 0], [0, 0, -1.0]]) * 0.3
    psi = np.radians(90) * t
    c, s = np.cos(psi), np.sin(psi)
    rot = np.stack([np.stack([c, 0 * c, s], -1), np.stack([0 * c, 1 + 0 * c, 0 * c], -1),
                    np.stack([-s, 0 * c, c], -1)], -2)  # about +y: +z turns toward +x (the left)
    pos = np.einsum("tab,jb->tja", rot, ring)
    assert tc.clip_features(pos)[tc.FEATURE_NAMES.index("yaw")] == pytest.approx(np.pi / 2, rel=1e-6)


def test_bad_feature_input_raises():
    with pytest.raises(tc.TextConsistencyError):
        tc.clip_features(np.zeros((3, 4, 3)))
    with pytest.raises(tc.TextConsistencyError):
        tc.clip_features(np.full((10, 4, 3), np.nan))


# ------------------------------------------------------------------------------ the classifier
@pytest.fixture(scope="module")
def data():
    """A small train set (seed 7001) and a held-out one on fresh skeletons (seed 7002)."""
    train = tc.zoo_dataset(tc.TRAIN_SEED, clips_per_motion=6)
    test = tc.zoo_dataset(tc.TEST_SEED, clips_per_motion=3)
    return train, test


def test_classifier_beats_chance_on_held_out_clips_and_fails_on_shuffled_labels(data):
    train, test = data
    chance = max(1 / len(tc.ACTIONS), np.bincount(test.labels).max() / len(test.labels))
    model = tc.fit(train.features, train.labels)
    acc = tc.top_k_accuracy(model.probabilities(test.features), test.labels, 1)
    assert acc > 0.85 and acc > chance + 0.6
    shuffled = tc.fit(train.features, np.random.default_rng(0).permutation(train.labels))
    acc_shuffled = tc.top_k_accuracy(shuffled.probabilities(test.features), test.labels, 1)
    assert acc_shuffled < chance + 0.12


def test_classifier_is_topology_agnostic_on_a_held_out_family(data):
    train, test = data
    keep = np.asarray(train.families) != "spider"
    model = tc.fit(train.features[keep], train.labels[keep])
    spider = np.asarray(test.families) == "spider"
    assert tc.top_k_accuracy(model.probabilities(test.features[spider]), test.labels[spider], 1) > 0.8


def test_save_load_round_trip_and_the_bundled_judge(data, tmp_path):
    train, test = data
    model = tc.fit(train.features, train.labels)
    model.save(tmp_path / "judge.npz")
    again = tc.ActionClassifier.load(tmp_path / "judge.npz")
    assert np.allclose(again.logits(test.features), model.logits(test.features), atol=1e-4)
    bundled = tc.ActionClassifier.load()
    assert bundled.actions == tc.ACTIONS and bundled.meta["report"]["top1"] > 0.95
    assert tc.top_k_accuracy(bundled.probabilities(test.features), test.labels, 1) > 0.9
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(tc.TextConsistencyError):
        tc.ActionClassifier.load(tmp_path / "bad.npz")


def test_the_bundled_judge_recognises_a_real_truebones_walk():
    from unimate_jax import io

    from conftest import CHICKEN_BVH

    judge = tc.ActionClassifier.load()
    assert judge.predict(tc.animation_features(io.load_bvh(CHICKEN_BVH))) == ["walk"]


def test_scores_top_k_r_precision_and_unmapped_prompts():
    p = np.array([[0.7, 0.2, 0.1], [0.2, 0.3, 0.5], [0.1, 0.6, 0.3]])
    y = np.array([0, 1, 1])
    assert tc.top_k_accuracy(p, y, 1) == pytest.approx(2 / 3)
    assert tc.top_k_accuracy(p, y, 2) == 1.0
    assert tc.r_precision(p, y, [0, 1], 1) == 1.0  # class 2 is no candidate: row 1 ranks right
    judge = tc.ActionClassifier.load()
    feats = np.zeros((3, len(tc.FEATURE_NAMES)))
    out = tc.score_prompts(judge, feats, ["walks forward", "A crab eats.", "jumps"])
    assert out["clips"] == 2 and out["unmapped"] == 1 and out["candidates"] == ["jump", "walk"]
    none = tc.score_prompts(judge, feats[:1], ["A crab eats."])
    assert none["clips"] == 0 and np.isnan(none["top1"])


def test_train_judge_command_writes_a_judge_that_loads(tmp_path, capsys):
    """`unimate train-judge` (a small run): the file it writes loads, and its report is measured."""
    import json

    from unimate_jax import cli

    out = tmp_path / "judge.npz"
    assert cli.main(["train-judge", "--out", str(out), "--clips-per-motion", "3"]) == 0
    stdout = capsys.readouterr().out
    assert stdout.rstrip().endswith(f"wrote {out}")
    report = json.loads(stdout[: stdout.rindex("wrote ")])
    judge = tc.ActionClassifier.load(out)
    assert judge.actions == tc.ACTIONS and judge.meta["report"] == report
    assert report["top1"] > report["chance"] + 0.3 and report["shuffled_top1"] < report["top1"]
    assert cli.main(["train-judge", "--out", str(tmp_path / "j.npz"), "--clips-per-motion", "x"]) == 2
    assert not (tmp_path / "j.npz").exists()
