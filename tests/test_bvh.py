"""BVH reader/writer: real Truebones clips, random trees, conventions and malformed input."""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from unimate_jax import kinematics
from unimate_jax.errors import UnimateError
from unimate_jax.io.bvh import EULER_ORDERS, load_bvh, save_bvh
from unimate_jax.io.errors import BVHError, FormatError

CLIPS = ["Chicken_EggLaying", "Chicken_IdlePecking", "Chicken_TPOSE", "Chicken_Walk"]
# The packaged copy: runs without ../shared/data.
ASSET_WALK = Path(__file__).resolve().parents[1] / "unimate_jax/assets/truebones_chicken/Chicken_Walk.bvh"


def _rel_err(a, b):
    return float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-12))


def _write(tmp_path, text, name="clip.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


# A small valid file: 3 joints, mixed channel orders, a non-root joint with position channels
# in a permuted order, a zero-channel joint, an End Site, braces on the name line.
SMALL = """HIERARCHY
ROOT root
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT a {
    OFFSET 0 1 0
    CHANNELS 6 Zposition Xposition Yposition Xrotation Zrotation Yrotation
    JOINT b
    {
      OFFSET 0 2 0
      CHANNELS 0
      End Site
      {
        OFFSET 0 0.5 0
      }
    }
  }
  JOINT c
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0.5 1.5 2.5 10 20 30 7 8 9 40 50 60 5 15 25
0.6 1.6 2.6 11 21 31 7.5 8.5 9.5 41 51 61 6 16 26
"""


def test_small_file_conventions(tmp_path):
    anim = load_bvh(_write(tmp_path, SMALL))
    skel = anim.skeleton
    # DFS (root, a, b, c) becomes BFS (root, a, c, b).
    assert skel.names == ("root", "a", "c", "b")
    np.testing.assert_array_equal(skel.parents, [0, 0, 0, 1])
    np.testing.assert_allclose(skel.offsets, [[1, 2, 3], [0, 1, 0], [1, 0, 0], [0, 2, 0]])
    assert skel.end_sites == ((3, (0.0, 0.5, 0.0)),)
    assert anim.fps == pytest.approx(25.0)
    assert anim.num_frames == 2 and anim.name == "clip"
    np.testing.assert_allclose(anim.root_positions, [[0.5, 1.5, 2.5], [0.6, 1.6, 2.6]])
    # Non-root position channels replace the OFFSET, in their own axis order (Z X Y).
    assert anim.local_translations is not None
    np.testing.assert_allclose(anim.local_translations[:, 1], [[8, 9, 7], [8.5, 9.5, 7.5]])
    np.testing.assert_allclose(anim.local_translations[:, 2], [[1, 0, 0]] * 2)
    # Intrinsic Euler in file order == scipy's uppercase convention; scipy quats are xyzw.
    def ref(order, angles):
        return Rotation.from_euler(order, angles, degrees=True).as_matrix()

    from unimate_jax.rotations import quat_to_matrix
    mats = quat_to_matrix(anim.rotations)
    np.testing.assert_allclose(mats[0, 0], ref("YXZ", [10, 20, 30]), atol=1e-12)
    np.testing.assert_allclose(mats[1, 1], ref("XZY", [41, 51, 61]), atol=1e-12)
    np.testing.assert_allclose(mats[0, 2], ref("ZYX", [5, 15, 25]), atol=1e-12)
    np.testing.assert_allclose(mats[:, 3], np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-15)
    # World position of b, computed independently with scipy.
    pos = kinematics.world_positions(anim)
    r_root, r_a = ref("YXZ", [10, 20, 30]), ref("XZY", [40, 50, 60])
    expect_a = np.array([0.5, 1.5, 2.5]) + r_root @ np.array([8, 9, 7])
    np.testing.assert_allclose(pos[0, 1], expect_a, atol=1e-12)
    np.testing.assert_allclose(pos[0, 3], expect_a + r_root @ r_a @ np.array([0, 2, 0]), atol=1e-12)


def test_root_only_positions_give_no_local_translations(tmp_path):
    text = SMALL.replace("CHANNELS 6 Zposition Xposition Yposition Xrotation Zrotation Yrotation",
                         "CHANNELS 3 Xrotation Zrotation Yrotation")
    rows = text.split("Frame Time: 0.04\n")[1].splitlines()
    cut = [" ".join(r.split()[:6] + r.split()[9:]) for r in rows]
    text = text.split("Frame Time: 0.04\n")[0] + "Frame Time: 0.04\n" + "\n".join(cut) + "\n"
    anim = load_bvh(_write(tmp_path, text))
    assert anim.local_translations is None
    np.testing.assert_allclose(anim.translations()[:, 1], [[0, 1, 0]] * 2)


@pytest.fixture(scope="module")
def egg():
    return load_bvh(ASSET_WALK.parent / "Chicken_EggLaying.bvh")


def test_chicken_contents(egg):
    skel = egg.skeleton
    assert skel.num_joints == 41 and egg.num_frames == 201 and egg.fps == 30.0
    assert skel.names[0] == "Hips" and "Bip01_Pelvis" in skel.names
    assert len(skel.end_sites) == 13
    assert egg.local_translations is not None  # Truebones: six channels on every joint
    np.testing.assert_allclose(egg.root_positions[0], [-3.37174, 12.9706, 0.0])
    np.testing.assert_allclose(skel.offsets[0], [-5.66989, 14.5892, -1.04108])
    ref = Rotation.from_euler("ZXY", [-102.73, -87.5121, -11.6526], degrees=True).as_quat()
    q = egg.rotations[0, 0]
    assert abs(abs(np.dot(q, np.roll(ref, 1))) - 1.0) < 1e-12
    # BFS: depths never decrease.
    assert np.all(np.diff(skel.depths) >= 0)
    # Tail_01's translation channel replaces its OFFSET.
    j = skel.names.index("BN_Tail_01")
    np.testing.assert_allclose(egg.local_translations[0, j], [-1.93658, -0.0537004, -2.5034e-06])


@pytest.mark.parametrize("clip", CLIPS)
def test_chicken_round_trip(clip, request, tmp_path):
    # Three clips ship in the package; the T-pose only in ../shared/data (skipped without it).
    folder = request.getfixturevalue("chicken_dir") if clip == "Chicken_TPOSE" else ASSET_WALK.parent
    a = load_bvh(folder / f"{clip}.bvh")
    save_bvh(tmp_path / "out.bvh", a)
    b = load_bvh(tmp_path / "out.bvh")
    assert b.skeleton.names == a.skeleton.names
    np.testing.assert_array_equal(b.skeleton.parents, a.skeleton.parents)
    np.testing.assert_allclose(b.skeleton.offsets, a.skeleton.offsets, rtol=1e-8)
    assert b.skeleton.end_sites == a.skeleton.end_sites
    assert b.fps == a.fps and b.num_frames == a.num_frames
    assert _rel_err(kinematics.world_positions(a), kinematics.world_positions(b)) < 1e-4
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]  # no temp file left


@pytest.mark.parametrize("seed", range(6))
def test_random_tree_round_trip(seed, random_animation, tmp_path):
    rng = np.random.default_rng(100 + seed)
    a = random_animation(seed, num_joints=int(rng.integers(1, 14)), num_frames=4,
                         translations=bool(seed % 2), fps=float(rng.choice([24.0, 30.0, 60.0, 12.5])))
    orders = [str(rng.choice(EULER_ORDERS)) for _ in range(a.num_joints)]
    save_bvh(tmp_path / "r.bvh", a, order=orders)
    b = load_bvh(tmp_path / "r.bvh")
    np.testing.assert_array_equal(b.skeleton.parents, a.skeleton.parents)
    assert b.skeleton.names == a.skeleton.names
    assert len(b.skeleton.end_sites) == len(a.skeleton.end_sites)
    for (ja, oa), (jb, ob) in zip(a.skeleton.end_sites, b.skeleton.end_sites):
        assert ja == jb
        np.testing.assert_allclose(ob, oa, rtol=1e-7, atol=1e-8)
    assert b.fps == pytest.approx(a.fps, rel=1e-8)
    assert (b.local_translations is None) == (a.local_translations is None)
    assert _rel_err(kinematics.world_positions(a), kinematics.world_positions(b)) < 1e-6
    # Same rotations up to quaternion sign.
    dots = np.abs(np.sum(a.rotations * b.rotations, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-7)
    # A second load -> save -> load is stable too.
    save_bvh(tmp_path / "r2.bvh", b, positions="all")
    c = load_bvh(tmp_path / "r2.bvh")
    assert c.local_translations is not None
    assert _rel_err(kinematics.world_positions(b), kinematics.world_positions(c)) < 1e-6


def test_deep_chain_round_trip(tmp_path):
    from unimate_jax.animation import Animation
    from unimate_jax.skeleton import Skeleton

    j = 1500  # deeper than Python's recursion limit: parser and writer must not recurse
    skel, _ = Skeleton.from_parents([-1] + list(range(j - 1)), np.tile([0.0, 0.1, 0.0], (j, 1)),
                                    [f"s{i}" for i in range(j)])
    q = np.tile([1.0, 0, 0, 0], (1, j, 1))
    a = Animation(skel, q, np.zeros((1, 3)), fps=30)
    save_bvh(tmp_path / "chain.bvh", a)
    b = load_bvh(tmp_path / "chain.bvh")
    assert b.num_joints == j


def test_failed_save_keeps_existing_file(tmp_path, random_animation):
    a = random_animation(0)
    out = tmp_path / "keep.bvh"
    out.write_text("precious")
    with pytest.raises(BVHError, match="rotation order"):
        save_bvh(out, a, order="XXY")
    assert out.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.bvh"]


def _lines(text):
    return text.splitlines()


def _motion_line(k):
    """1-based line number of frame k of SMALL."""
    return _lines(SMALL).index("Frame Time: 0.04") + 2 + k


BAD = [
    # (description, transform of SMALL, message fragment, line number)
    ("unknown channel", lambda s: s.replace("Yrotation Xrotation Zrotation", "Yrotation Xrotation Wrotation"),
     "unknown channel 'Wrotation'", 5),
    ("repeated axis", lambda s: s.replace("Zrotation Yrotation Xrotation", "Zrotation Zrotation Xrotation"),
     "rotation channels 'ZZX'", 22),
    ("channels 5", lambda s: s.replace("CHANNELS 3 Zrotation Yrotation Xrotation",
                                       "CHANNELS 5 Zrotation Yrotation Xrotation"), "CHANNELS 5", 22),
    ("missing close brace", lambda s: s.replace("  }\n  JOINT c", "  JOINT c"), "expected", None),
    ("bad token", lambda s: s.replace("OFFSET 0 2 0", "OFSET 0 2 0"), "unexpected token 'OFSET'", 11),
    ("non-numeric offset", lambda s: s.replace("OFFSET 1 0 0", "OFFSET 1 zero 0"),
     "expected a number for OFFSET, got 'zero'", 21),
    ("short frame", lambda s: s.replace("5 15 25\n", "5 15\n"), "frame 0 has 14 values, expected 15",
     _motion_line(0)),
    ("long frame", lambda s: s.replace("6 16 26\n", "6 16 26 1\n"), "frame 1 has 16 values",
     _motion_line(1)),
    ("cut mid-line", lambda s: s[:s.rindex("41 51")], "frame 1 has 9 values, expected 15", _motion_line(1)),
    ("no motion lines", lambda s: s[:s.index("0.5 1.5 2.5 10")], "truncated MOTION: 2 frames declared, none found",
     _motion_line(0) - 1),
    ("extra non-numeric line", lambda s: s + "x " * 15 + "\n", "non-numeric value 'x' in frame 2",
     _motion_line(2)),
    ("non-numeric value", lambda s: s.replace("40 50 60", "40 fifty 60"), "non-numeric value 'fifty' in frame 0",
     _motion_line(0)),
    ("nan", lambda s: s.replace("41 51 61", "41 nan 61"), "non-finite value 'nan' in frame 1", _motion_line(1)),
    ("inf", lambda s: s.replace("0.6 1.6", "-inf 1.6"), "non-finite value '-inf' in frame 1", _motion_line(1)),
    ("zero frame time", lambda s: s.replace("Frame Time: 0.04", "Frame Time: 0"), "frame time must be positive",
     _motion_line(0) - 1),
    ("negative frame time", lambda s: s.replace("Frame Time: 0.04", "Frame Time: -0.04"),
     "frame time must be positive", _motion_line(0) - 1),
    ("empty hierarchy", lambda s: "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n", "empty hierarchy", 1),
    ("no hierarchy keyword", lambda s: s.replace("HIERARCHY", "HIERARCHIES"), "expected 'HIERARCHY'", 1),
    ("missing motion", lambda s: s.split("MOTION")[0], "missing MOTION", None),
    ("missing frames", lambda s: s.replace("Frames: 2", "Frames 2 x"), "expected 'Frames: <count>'", 26),
    ("two roots", lambda s: s.replace("MOTION", "ROOT r2\n{\n OFFSET 0 0 0\n}\nMOTION"), "several ROOT", 25),
    ("missing offset", lambda s: s.replace("    OFFSET 1 0 0\n", ""), "joint 'c' has no OFFSET", 19),
    ("cut inside hierarchy", lambda s: s[:s.index("JOINT c")], "unexpected end of hierarchy", None),
]


@pytest.mark.parametrize("desc,transform,fragment,line", BAD, ids=[b[0] for b in BAD])
def test_malformed_input(desc, transform, fragment, line, tmp_path):
    path = _write(tmp_path, transform(SMALL))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # refused outright, never "read with a warning" first
        with pytest.raises(BVHError) as info:
            load_bvh(path)
    msg = str(info.value)
    assert isinstance(info.value, FormatError) and isinstance(info.value, UnimateError)
    assert msg.startswith(f"{path}:"), msg
    assert fragment in msg, msg
    if line is not None:
        assert msg.startswith(f"{path}:{line}: "), msg
    assert "\n" not in msg


@pytest.mark.parametrize("declared", [1, 3, 5])
def test_frame_count_off_from_the_motion_lines_reads_the_lines_with_a_warning(declared, tmp_path):
    """Real exporters often write `Frames:` one off from the lines they hold (one more complete
    line, or one fewer): read the complete lines that are there, as Blender's importer does."""
    path = _write(tmp_path, SMALL.replace("Frames: 2", f"Frames: {declared}"))
    with pytest.warns(UserWarning, match=f"has 2 complete motion lines, the header says {declared}; reading 2"):
        anim = load_bvh(path)
    assert anim.num_frames == 2
    np.testing.assert_allclose(anim.root_positions, [[0.5, 1.5, 2.5], [0.6, 1.6, 2.6]])
    ref = load_bvh(_write(tmp_path, SMALL, "ref.bvh"))
    np.testing.assert_array_equal(anim.rotations, ref.rotations)


def test_matching_frame_count_gives_no_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_bvh(_write(tmp_path, SMALL)).num_frames == 2


def test_crlf_and_tabs(tmp_path):
    text = SMALL.replace("  ", "\t").replace("\n", "\r\n")
    a = load_bvh(_write(tmp_path, text))
    b = load_bvh(_write(tmp_path, SMALL, "plain.bvh"))
    np.testing.assert_allclose(kinematics.world_positions(a), kinematics.world_positions(b))


def test_names_with_spaces_round_trip(tmp_path):
    a = load_bvh(_write(tmp_path, SMALL.replace("JOINT c", "JOINT left wing")))
    assert "left wing" in a.skeleton.names
    save_bvh(tmp_path / "o.bvh", a)
    assert load_bvh(tmp_path / "o.bvh").skeleton.names == a.skeleton.names


def test_save_writes_requested_channels(tmp_path, random_animation):
    a = random_animation(3, num_joints=5)
    save_bvh(tmp_path / "o.bvh", a, order="YZX")
    text = (tmp_path / "o.bvh").read_text()
    chans = [ln.split()[1:] for ln in text.splitlines() if ln.strip().startswith("CHANNELS")]
    assert chans[0] == ["6", "Xposition", "Yposition", "Zposition", "Yrotation", "Zrotation", "Xrotation"]
    assert all(c == ["3", "Yrotation", "Zrotation", "Xrotation"] for c in chans[1:])
    assert os.linesep not in text or os.linesep == "\n"


# ----------------------------------------------------------------------------- layouts
# Written in save_bvh's own format (tabs, %.9g numbers), so a layout-preserving rewrite must give
# this HIERARCHY text back byte for byte. Root XYZ positions + ZYX rotations; a joint with six
# channels, rotations first; a joint with rotation order XZY; a CHANNELS 0 joint; permuted
# position axes; End Sites; DFS order (pelvis, spine, head, tail, leg) differs from BFS.
MIXED_HIERARCHY = """HIERARCHY
ROOT pelvis
{
\tOFFSET 0.5 10 -2
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT spine
\t{
\t\tOFFSET 0 3 0.25
\t\tCHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition
\t\tJOINT head
\t\t{
\t\t\tOFFSET 0 2 0
\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 1.5 0
\t\t\t}
\t\t}
\t}
\tJOINT tail
\t{
\t\tOFFSET 0 -1 -2.125
\t\tCHANNELS 0
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 0 -1
\t\t}
\t}
\tJOINT left leg
\t{
\t\tOFFSET 1 -3 0
\t\tCHANNELS 6 Yposition Xposition Zposition Yrotation Xrotation Zrotation
\t}
}
"""


def _mixed_text(frames=5, seed=0):
    """MIXED_HIERARCHY with random motion (Euler angles inside quat_to_euler's ranges)."""
    rng = np.random.default_rng(seed)
    n_chan = 6 + 6 + 3 + 0 + 6
    values = rng.uniform(-170, 170, size=(frames, n_chan))
    values[:, [4, 7, 13, 19]] = rng.uniform(-80, 80, size=(frames, 4))  # middle Euler angles
    pos = [0, 1, 2, 9, 10, 11, 15, 16, 17]
    values[:, pos] = rng.normal(size=(frames, 9)) * 5
    body = "\n".join(" ".join(f"{v:.9g}" for v in row) for row in values)
    return MIXED_HIERARCHY + f"MOTION\nFrames: {frames}\nFrame Time: 0.04\n{body}\n", values


def _motion_values(path):
    lines = path.read_text().split("MOTION\n")[1].splitlines()[2:]
    return np.array([ln.split() for ln in lines], float)


def test_read_layout(tmp_path):
    from unimate_jax.io.bvh import read_layout

    path = _write(tmp_path, _mixed_text()[0])
    layout = read_layout(path)
    assert layout.names == load_bvh(path).skeleton.names == ("pelvis", "spine", "tail", "left leg", "head")
    assert layout.parents == (0, 0, 0, 0, 1)
    assert layout.channels[0] == ("Xposition", "Yposition", "Zposition",
                                  "Zrotation", "Yrotation", "Xrotation")
    assert layout.channels[2] == ()
    assert [layout.rotation_order(j) for j in range(5)] == ["ZYX", "ZXY", None, "YXZ", "XZY"]
    assert [layout.has_position(j) for j in range(5)] == [True, True, False, True, False]
    assert layout.indent == "\t"
    assert read_layout(_write(tmp_path, SMALL, "small.bvh")).indent == "  "


def test_layout_round_trip_is_exact(tmp_path):
    from unimate_jax.io.bvh import read_layout

    text, values = _mixed_text()
    src = _write(tmp_path, text)
    a = load_bvh(src)
    save_bvh(tmp_path / "out.bvh", a, layout=read_layout(src))
    out = (tmp_path / "out.bvh").read_text()
    assert out.split("MOTION\n")[0] == MIXED_HIERARCHY
    assert out.split("MOTION\n")[1].splitlines()[:2] == ["Frames: 5", "Frame Time: 0.04"]
    np.testing.assert_allclose(_motion_values(tmp_path / "out.bvh"), values, rtol=0, atol=1e-6)
    b = load_bvh(tmp_path / "out.bvh")
    assert _rel_err(kinematics.world_positions(a), kinematics.world_positions(b)) < 1e-9
    np.testing.assert_allclose(np.abs(np.sum(a.rotations * b.rotations, -1)), 1.0, atol=1e-12)


def test_layout_round_trip_of_a_real_clip(tmp_path):
    from unimate_jax.io.bvh import read_layout

    src = ASSET_WALK
    a = load_bvh(src)
    layout = read_layout(src)
    assert all(len(c) == 6 for c in layout.channels) and layout.indent == "  "
    save_bvh(tmp_path / "out.bvh", a, layout=layout)
    head_in = src.read_text().split("MOTION")[0].splitlines()
    head_out = (tmp_path / "out.bvh").read_text().split("MOTION")[0].splitlines()
    assert len(head_in) == len(head_out)
    for x, y in zip(head_in, head_out):  # same lines, indentation and words; numbers equal as floats
        x = x.rstrip()
        assert x[:len(x) - len(x.lstrip())] == y[:len(y) - len(y.lstrip())], (x, y)
        tx, ty = x.split(), y.split()
        assert len(tx) == len(ty) and tx[:1] == ty[:1], (x, y)
        for u, v in zip(tx, ty):
            try:
                assert float(u) == float(v), (x, y)
            except ValueError:
                assert u == v, (x, y)
    np.testing.assert_allclose(_motion_values(tmp_path / "out.bvh"), _motion_values(src), rtol=0, atol=1e-6)
    b = load_bvh(tmp_path / "out.bvh")
    assert b.skeleton.end_sites == a.skeleton.end_sites and b.skeleton.names == a.skeleton.names
    np.testing.assert_allclose(b.local_translations, a.local_translations, atol=1e-9)


def test_layout_with_new_motion(tmp_path):
    from unimate_jax.io.bvh import read_layout

    layout = read_layout(ASSET_WALK)
    skel = load_bvh(ASSET_WALK).skeleton
    rng = np.random.default_rng(7)
    q = rng.normal(size=(3, skel.num_joints, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    from unimate_jax.animation import Animation

    a = Animation(skel, q, rng.normal(size=(3, 3)), fps=30.0)  # no local translations: rest offsets
    save_bvh(tmp_path / "new.bvh", a, layout=layout)
    assert read_layout(tmp_path / "new.bvh") == layout
    b = load_bvh(tmp_path / "new.bvh")
    np.testing.assert_allclose(np.abs(np.sum(a.rotations * b.rotations, -1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(b.root_positions, a.root_positions, atol=1e-8)
    np.testing.assert_allclose(b.translations()[:, 1:], a.translations()[:, 1:], atol=1e-8)
    assert _rel_err(kinematics.world_positions(a), kinematics.world_positions(b)) < 1e-8


def test_layout_drops_motion_without_channels_with_a_warning(tmp_path):
    from unimate_jax.io.bvh import read_layout

    src = _write(tmp_path, _mixed_text()[0])
    a = load_bvh(src)
    q = a.rotations.copy()
    q[:, 2] = [np.cos(0.2), np.sin(0.2), 0, 0]  # rotate 'tail' (CHANNELS 0)
    with pytest.warns(UserWarning, match=r"no channels for 1 motion part\(s\).*'tail' rotation"):
        save_bvh(tmp_path / "o.bvh", a.replace(rotations=q), layout=read_layout(src))
    assert (tmp_path / "o.bvh").read_text().split("MOTION\n")[0] == MIXED_HIERARCHY


def test_layout_errors(tmp_path):
    from unimate_jax.io.bvh import BVHLayout, read_layout

    layout = read_layout(_write(tmp_path, _mixed_text()[0]))
    small = load_bvh(_write(tmp_path, SMALL, "small.bvh"))
    with pytest.raises(BVHError, match="the layout's skeleton"):
        save_bvh(tmp_path / "o.bvh", small, layout=layout)
    assert not (tmp_path / "o.bvh").exists()
    with pytest.raises(BVHError, match="rotation channels 'XXY'"):
        BVHLayout(("a",), (0,), (("Xrotation", "Xrotation", "Yrotation"),))
    with pytest.raises(BVHError, match="unknown channel 'Wrotation'"):
        BVHLayout(("a",), (0,), (("Wrotation",),))
