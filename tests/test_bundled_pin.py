"""The bundled model's clips for fixed seeds equal the pinned ones (`tests/data/bundled_pin/`)
within 1e-5 in the model's units (rotations as unit quaternions, root positions over the rig's
diameter, 235 asset units): plain sampling, in-betweening, editing, a chain and a windowed long
clip. float32 rounding moves them by ~4e-7."""
from __future__ import annotations

import importlib.util
import pathlib

import numpy as np
import pytest

HERE = pathlib.Path(__file__).resolve().parent / "data" / "bundled_pin"


@pytest.fixture(scope="module")
def produced():
    from unimate_jax.inference import Animator

    spec = importlib.util.spec_from_file_location("make_pin", HERE / "make_pin.py")
    make_pin = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_pin)
    return make_pin.flatten(make_pin.cases(Animator.load()))


def test_clips_match_the_pin(produced):
    pinned = np.load(HERE / "pin.npz")
    assert sorted(produced) == sorted(pinned.files)
    from unimate_jax import io

    diameter = io.load(HERE.parents[2] / "unimate_jax/assets/demo_quadruped.glb").skeleton.diameter()
    for key in pinned.files:
        scale = diameter if key.endswith("root_positions") else 1.0
        np.testing.assert_allclose(produced[key] / scale, pinned[key] / scale, atol=1e-5, rtol=0,
                                   err_msg=key)
    # The pin is not degenerate: clips move and differ between prompts and samples.
    assert np.ptp(pinned["animate/0/root_positions"][:, 2]) > 1e-3
    assert not np.allclose(pinned["animate/0/rotations"], pinned["animate/1/rotations"], atol=1e-3)
