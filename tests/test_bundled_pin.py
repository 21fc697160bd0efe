"""The bundled model's clips for fixed seeds equal the pinned ones (`tests/data/bundled_pin/`)
within 1e-5: plain sampling, in-betweening, editing, a chain and a windowed long clip."""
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
    for key in pinned.files:
        np.testing.assert_allclose(produced[key], pinned[key], atol=1e-5, rtol=0, err_msg=key)
    # The pin is not degenerate: clips move and differ between prompts and samples.
    assert np.ptp(pinned["animate/0/root_positions"][:, 2]) > 1e-3
    assert not np.allclose(pinned["animate/0/rotations"], pinned["animate/1/rotations"], atol=1e-3)
