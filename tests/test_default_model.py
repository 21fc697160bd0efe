"""The bundled default model on skeletons it was never trained on (configs/default.py holds out
the `spider` family and the Blender `.L/.R` naming style): text control and physical sanity.

Figures for more rigs and samples: `python benchmarks/bench_default_model.py` (docs/animate.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from unimate_jax.inference import model_file


@pytest.fixture(scope="module")
def default_animator():
    from unimate_jax.inference import Animator

    return Animator.load()


def test_the_bundled_model_is_small_and_complete():
    mf = model_file.load()
    assert model_file.DEFAULT_MODEL.stat().st_size < 30e6
    assert mf.config.data.text_encoder == "minilm" and mf.config.model.num_frames == 60
    assert "spider" not in mf.config.data.zoo_families
    assert "blender" not in mf.config.data.zoo_name_styles
    assert mf.step > 0


@pytest.fixture(scope="module")
def spider_rows(default_animator):
    from unimate_jax.eval.control_check import control_table
    from unimate_jax.eval.splits import load_split_config, zoo_split_rigs

    split = load_split_config("zoo_heldout:families=spider,styles=blender,seen=")
    rigs = zoo_split_rigs(split)
    assert len(rigs) == 1 and rigs[0].rig.skeleton.names[3].endswith(".L")  # the held-out naming style
    return {r["kind"]: r for r in control_table(default_animator, split, samples=1)}


def test_walk_moves_and_standing_stays(spider_rows):
    walk, stand = spider_rows["walk"], spider_rows["stand"]
    assert walk["travel"] >= 0.3, walk
    assert stand["travel"] < 0.5 * walk["travel"], (walk, stand)


def test_jump_lifts_the_root(spider_rows):
    assert spider_rows["jump"]["lift"] > spider_rows["stand"]["lift"]
    assert spider_rows["jump"]["lift"] > 0.02


def test_every_clip_articulates_stays_above_ground_and_keeps_bones(spider_rows):
    for row in spider_rows.values():
        assert row["finite"]
        assert row["articulation"] > 0.2, row          # degrees per frame: not a frozen pose
        assert row["worst_penetration"] < 0.02, row    # under 2% of the body height
        assert row["bone_error"] < 1e-6, row


@pytest.mark.slow
def test_held_out_naming_styles_on_seen_families(default_animator):
    """Biped, quadruped and bird rigs spelled in the held-out Blender style and as unnamed
    `Bone.001` chains (the figures of docs/animate.md come from the benchmark's larger run)."""
    from unimate_jax.eval.control_check import control_table, summarize
    from unimate_jax.eval.splits import load_split_config

    split = load_split_config("zoo_heldout:families=,styles=blender+unnamed,seen=biped+quadruped+bird")
    for s in summarize(control_table(default_animator, split, samples=1)):
        assert s["finite"] and s["bone_error"] < 1e-6, s
        # Measured (docs/animate.md): walking moves 0.76-1.3 body heights, standing < 1/10 of it.
        assert s["walk_travel"] >= 0.3 and s["stand_travel"] < 0.5 * s["walk_travel"], s
        assert s["jump_lift"] > s["stand_lift"] and s["penetration"] < 0.02, s
