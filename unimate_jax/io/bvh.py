"""BVH (Biovision Hierarchy) reader and writer.

Reading: a tokenizing parser for the HIERARCHY block that tracks line numbers, then bulk numeric
parsing of the MOTION block (one `split` per line, one vectorised float conversion), so a 500 KB
Truebones clip parses in a few tens of milliseconds. Any rotation order per joint, position
channels on any joint, End Sites and any frame time are supported.

Conventions (the usual BVH ones):
- Rotation channels are intrinsic Euler angles in degrees, applied in file order:
  `R = R_first @ R_second @ R_third` ("Zrotation Xrotation Yrotation" -> order "ZXY").
- Position channels of the root are its world position (they replace the root OFFSET); position
  channels of any other joint are its local translation and replace its OFFSET
  (`Animation.local_translations`). When only the root has position channels,
  `local_translations` is None.
- The file's DFS joint order is re-serialised breadth-first by `Skeleton.from_parents`.

Round trips: `read_layout(path)` returns the file's channel layout (`BVHLayout`: which joints have
position channels, each joint's rotation order, the order of channels within a joint), and
`save_bvh(..., layout=layout)` writes exactly that layout back, so a pipeline gets its own joint
names, hierarchy, OFFSETs, End Sites and CHANNELS lines with new motion.
"""
from __future__ import annotations

import dataclasses
import os
import re
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.fileio import atomic_write_text
from unimate_jax.io.errors import BVHError
from unimate_jax.skeleton import Skeleton, SkeletonError

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_CHANNELS = {f"{a}{kind}": (kind, "XYZ".index(a.upper()))
             for a in "xyzXYZ" for kind in ("position", "rotation")}
_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_BAD_NAME = re.compile(r"[{}\r\n\t]")  # braces and line breaks in names would break the grammar


class FrameCountWarning(UserWarning):
    """A BVH whose `Frames:` count differs from its complete motion lines (a cut-off file, or an
    exporter one off): the lines are read. The CLI prints it as one `note:` line."""

    def __init__(self, path, lines: int, declared: int):
        # The fields are the args, so a copy (pickle, pytest-xdist) is rebuilt from them.
        super().__init__(str(path), lines, declared)
        self.path, self.lines, self.declared = str(path), lines, declared

    def __str__(self) -> str:
        return (f"{self.path} has {self.lines} complete motion lines, the header says "
                f"{self.declared}; reading {self.lines}")


@dataclasses.dataclass(frozen=True)
class BVHLayout:
    """The channel layout of a BVH file, per joint in the skeleton's BFS order.

    Attributes:
      names: J joint names (as `Skeleton.names`).
      parents: J BFS parent indices (parents[0] == 0).
      channels: per joint, its channel names in file order, e.g.
        ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"), or ().
      indent: the file's indentation step (a tab, or spaces), so a rewrite looks the same.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    channels: tuple[tuple[str, ...], ...]
    indent: str = "\t"

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        object.__setattr__(self, "channels", tuple(tuple(str(c) for c in cs) for cs in self.channels))
        if not self.indent or set(self.indent) - {" ", "\t"}:
            raise BVHError(f"BVH layout: indent must be tabs or spaces, got {self.indent!r}")
        if not len(self.names) == len(self.parents) == len(self.channels):
            raise BVHError(f"BVH layout: {len(self.names)} names, {len(self.parents)} parents and "
                           f"{len(self.channels)} channel lists (expected one per joint)")
        for name, chans in zip(self.names, self.channels):
            for c in chans:
                if c not in _CHANNELS:
                    raise BVHError(f"BVH layout: unknown channel {c!r} on joint {name!r}")
            for kind in ("position", "rotation"):
                axes = [_CHANNELS[c][1] for c in chans if _CHANNELS[c][0] == kind]
                if axes and sorted(axes) != [0, 1, 2]:
                    raise BVHError(f"BVH layout: joint {name!r} has {kind} channels "
                                   f"{''.join('XYZ'[a] for a in axes)!r}; expected X, Y, Z once each")

    def rotation_order(self, j: int) -> str | None:
        """Euler order of joint j's rotation channels ("ZXY", ...), None without rotation channels."""
        axes = ["XYZ"[_CHANNELS[c][1]] for c in self.channels[j] if _CHANNELS[c][0] == "rotation"]
        return "".join(axes) or None

    def has_position(self, j: int) -> bool:
        return any(_CHANNELS[c][0] == "position" for c in self.channels[j])


class _Joint:
    __slots__ = ("name", "parent", "line", "offset", "channels", "channel_names", "channel_line")

    def __init__(self, name: str, parent: int, line: int):
        self.name, self.parent, self.line = name, parent, line
        self.offset: tuple[float, float, float] | None = None
        self.channels: list[tuple[str, int]] | None = None  # (kind, axis) in file order
        self.channel_names: tuple[str, ...] = ()  # as written in the file
        self.channel_line = line


class _Tokens:
    """Hierarchy tokens with their 1-based line numbers."""

    def __init__(self, path: str, lines: Sequence[str], first: int, last: int):
        self.path = path
        self.items: list[tuple[str, int]] = []
        for i in range(first, last):
            for tok in _TOKEN.findall(lines[i]):
                self.items.append((tok, i + 1))
        self.pos = 0
        self.end_line = last  # line number reported for "unexpected end"

    def error(self, line: int, msg: str) -> BVHError:
        return BVHError(f"{self.path}:{line}: {msg}")

    def peek(self) -> tuple[str | None, int]:
        if self.pos < len(self.items):
            return self.items[self.pos]
        return None, self.end_line

    def next(self, what: str) -> tuple[str, int]:
        tok, line = self.peek()
        if tok is None:
            raise self.error(line, f"unexpected end of hierarchy, expected {what}")
        self.pos += 1
        return tok, line

    def expect(self, value: str) -> int:
        tok, line = self.next(repr(value))
        if tok != value:
            raise self.error(line, f"expected {value!r}, got {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(line, f"expected a number for {what}, got {tok!r}") from None
        if not np.isfinite(value):
            raise self.error(line, f"non-finite value {tok!r} for {what}")
        return value

    def name(self, keyword_line: int, what: str) -> str:
        """A joint name: every token on the keyword's line up to '{' (names may hold spaces)."""
        parts = []
        while True:
            tok, line = self.peek()
            if tok is None or tok in "{}" or line != keyword_line:
                break
            parts.append(tok)
            self.pos += 1
        if not parts:
            raise self.error(keyword_line, f"missing name after {what}")
        return " ".join(parts)


def _parse_hierarchy(tokens: _Tokens) -> tuple[list[_Joint], list[tuple[int, tuple]]]:
    """Parses ROOT ... into joints in file (DFS) order and End Sites (joint, offset)."""
    joints: list[_Joint] = []
    end_sites: list[tuple[int, tuple]] = []
    tok, line = tokens.next("ROOT")
    if tok != "ROOT":
        raise tokens.error(line, f"expected 'ROOT', got {tok!r}")
    joints.append(_Joint(tokens.name(line, "ROOT"), -1, line))
    tokens.expect("{")
    # Stack of open blocks: joint index, or ("end", joint, line) for End Site blocks.
    stack: list = [0]
    end_offset: list = [None]
    while stack:
        tok, line = tokens.next("'}'")
        top = stack[-1]
        in_end = isinstance(top, tuple)
        if tok == "OFFSET":
            off = tuple(tokens.number("OFFSET") for _ in range(3))
            if in_end:
                if end_offset[-1] is not None:
                    raise tokens.error(line, "End Site has two OFFSETs")
                end_offset[-1] = off
            else:
                if joints[top].offset is not None:
                    raise tokens.error(line, f"joint {joints[top].name!r} has two OFFSETs")
                joints[top].offset = off
        elif tok == "CHANNELS":
            if in_end:
                raise tokens.error(line, "End Site cannot have CHANNELS")
            joint = joints[top]
            if joint.channels is not None:
                raise tokens.error(line, f"joint {joint.name!r} has two CHANNELS lines")
            count_tok, _ = tokens.next("the channel count")
            if not count_tok.isdigit():
                raise tokens.error(line, f"expected a channel count after CHANNELS, got {count_tok!r}")
            count = int(count_tok)
            if count not in (0, 3, 6):
                raise tokens.error(line, f"joint {joint.name!r} has CHANNELS {count}; "
                                         "expected 0, 3 or 6")
            channels, names = [], []
            for _ in range(count):
                name, nline = tokens.next("a channel name")
                if name not in _CHANNELS:
                    raise tokens.error(nline, f"unknown channel {name!r} on joint {joint.name!r} "
                                              "(expected Xposition..Zrotation)")
                channels.append(_CHANNELS[name])
                names.append(name)
            for kind in ("position", "rotation"):
                axes = [a for k, a in channels if k == kind]
                if axes and sorted(axes) != [0, 1, 2]:
                    names = "".join("XYZ"[a] for a in axes)
                    raise tokens.error(line, f"joint {joint.name!r} has {kind} channels {names!r}; "
                                             "expected each of X, Y, Z exactly once")
            joint.channels, joint.channel_line = channels, line
            joint.channel_names = tuple(names)
        elif tok == "JOINT":
            if in_end:
                raise tokens.error(line, "End Site cannot contain a JOINT")
            joints.append(_Joint(tokens.name(line, "JOINT"), top, line))
            tokens.expect("{")
            stack.append(len(joints) - 1)
            end_offset.append(None)
        elif tok == "End":
            if in_end:
                raise tokens.error(line, "nested End Site")
            nxt, nline = tokens.peek()
            if nxt == "Site":
                tokens.pos += 1
            tokens.expect("{")
            stack.append(("end", top, line))
            end_offset.append(None)
        elif tok == "}":
            stack.pop()
            off = end_offset.pop()
            if in_end:
                if off is None:
                    raise tokens.error(top[2], "End Site without OFFSET")
                end_sites.append((top[1], off))
            elif joints[top].offset is None:
                raise tokens.error(joints[top].line, f"joint {joints[top].name!r} has no OFFSET")
        elif tok == "ROOT":
            raise tokens.error(line, "'ROOT' inside a joint block (missing '}')")
        else:
            raise tokens.error(line, f"unexpected token {tok!r}")
    tok, line = tokens.peek()
    if tok == "ROOT":
        raise tokens.error(line, "several ROOT joints (only one skeleton per file is supported)")
    if tok is not None:
        raise tokens.error(line, f"unexpected token {tok!r} after the hierarchy (missing MOTION?)")
    return joints, end_sites


_FRAMES = re.compile(r"^\s*Frames\s*:\s*(\S+)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^\s*Frame\s+Time\s*:\s*(\S+)\s*$", re.IGNORECASE)


def _next_nonblank(lines: Sequence[str], i: int) -> int:
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _parse_motion(path: str, lines: Sequence[str], start: int, num_channels: int) -> tuple[np.ndarray, float]:
    """Parses the lines after MOTION into (T, C) values and the frame time."""
    def err(i: int, msg: str) -> BVHError:
        return BVHError(f"{path}:{i + 1}: {msg}")

    i = _next_nonblank(lines, start)
    m = _FRAMES.match(lines[i]) if i < len(lines) else None
    if m is None:
        raise err(min(i, len(lines) - 1), "expected 'Frames: <count>' after MOTION")
    if not m.group(1).isdigit():
        raise err(i, f"frame count must be a non-negative integer, got {m.group(1)!r}")
    num_frames = int(m.group(1))
    i = _next_nonblank(lines, i + 1)
    m = _FRAME_TIME.match(lines[i]) if i < len(lines) else None
    if m is None:
        raise err(min(i, len(lines) - 1), "expected 'Frame Time: <seconds>' after Frames")
    try:
        frame_time = float(m.group(1))
    except ValueError:
        raise err(i, f"frame time must be a number, got {m.group(1)!r}") from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise err(i, f"frame time must be positive, got {m.group(1)}")

    rows, line_of = [], []
    for k in range(i + 1, len(lines)):
        parts = lines[k].split()
        if parts:
            rows.append(parts)
            line_of.append(k)
    # Only a line that is incomplete (or, below, not numeric) is refused: a frame count that
    # disagrees with complete lines is a common exporter slip (often one off either way).
    for r, parts in enumerate(rows):
        if len(parts) != num_channels:
            raise err(line_of[r], f"frame {r} has {len(parts)} values, expected {num_channels} "
                                  "(the number of channels in the hierarchy)")
    if not rows and num_frames:
        raise err(i, f"truncated MOTION: {num_frames} frames declared, none found")
    declared, num_frames = num_frames, len(rows)
    if num_frames == 0:
        return np.zeros((0, num_channels)), frame_time
    flat = [tok for parts in rows for tok in parts]
    try:
        values = np.array(flat, dtype=np.float64)
    except ValueError:
        for r, parts in enumerate(rows):  # slow path only to name the bad value
            for tok in parts:
                try:
                    float(tok)
                except ValueError:
                    raise err(line_of[r], f"non-numeric value {tok!r} in frame {r}") from None
        raise
    values = values.reshape(num_frames, num_channels)
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise err(line_of[r], f"non-finite value {rows[r][c]!r} in frame {r} (channel {c})")
    if declared != num_frames:  # warned only once every line is known to be good
        # Blender's importer and other common readers read the lines that are there too.
        warnings.warn(FrameCountWarning(path, num_frames, declared), stacklevel=3)
    return values, frame_time


def load_bvh(path: str | os.PathLike) -> Animation:
    """Reads a BVH file.

    Returns:
      An `Animation` on a BFS-ordered `Skeleton` (names, OFFSETs, End Sites from the file),
      fps = 1 / frame time, name = the file stem. `read_layout(path)` gives the channel layout.
      A `Frames:` count that differs from the complete motion lines present (real exporters are
      often one off, a cut-off file has fewer) reads the lines that are there, with a
      `FrameCountWarning` (a `UserWarning`).
    Raises:
      BVHError ("<file>:<line>: <what is wrong>") on malformed input (an incomplete or
      non-numeric motion line, ...); FileNotFoundError.
    """
    path = Path(path)
    lines, motion, joints, ends = _read_hierarchy(path)
    columns = []  # per joint: first column
    c = 0
    for joint in joints:
        columns.append(c)
        c += len(joint.channels or [])
    values, frame_time = _parse_motion(str(path), lines, motion + 1, c)
    return _to_animation(path, joints, ends, columns, values, frame_time)


def read_layout(path: str | os.PathLike) -> BVHLayout:
    """The channel layout of a BVH file, in the BFS joint order `load_bvh` uses (see `save_bvh`)."""
    path = Path(path)
    lines, _, joints, ends = _read_hierarchy(path)
    skel, order = _skeleton(path, joints, ends)
    indent = "\t"
    for line in lines[joints[0].line:joints[0].line + 3]:  # the root's OFFSET / CHANNELS line
        body = line.lstrip()
        if body.startswith(("OFFSET", "CHANNELS")):
            lead = line[:len(line) - len(body)]
            indent = lead if lead and not set(lead) - {" ", "\t"} else indent
            break
    return BVHLayout(skel.names, tuple(int(p) for p in skel.parents),
                     tuple(joints[i].channel_names for i in order), indent)


def _read_hierarchy(path: Path) -> tuple[list[str], int, list[_Joint], list]:
    """(lines, index of the MOTION line, joints in file order, End Sites)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except IsADirectoryError:
        raise BVHError(f"{path}:1: is a directory, not a BVH file") from None
    lines = text.splitlines()
    first = _next_nonblank(lines, 0)
    if first >= len(lines) or lines[first].split()[0] != "HIERARCHY":
        raise BVHError(f"{path}:{min(first, len(lines) - 1) + 1 if lines else 1}: "
                       "expected 'HIERARCHY' at the start of a BVH file")
    motion = next((i for i in range(first + 1, len(lines))
                   if lines[i].strip() == "MOTION"), len(lines))
    tokens = _Tokens(str(path), lines, first + 1, motion)
    if not tokens.items:
        raise BVHError(f"{path}:{first + 1}: empty hierarchy (no ROOT joint)")
    tokens.end_line = motion + 1 if motion < len(lines) else len(lines)
    if motion >= len(lines):
        _check_not_cut(tokens, len(lines))
    joints, ends = _parse_hierarchy(tokens)
    if motion >= len(lines):
        raise BVHError(f"{path}:{len(lines)}: missing MOTION section")
    return lines, motion, joints, ends


def _check_not_cut(tokens: _Tokens, last: int) -> None:
    """A file without MOTION whose hierarchy leaves a block open was cut off inside it: say so,
    rather than what the cut makes of the last token (a channel "Yrotatio", a number "0.")."""
    open_blocks: list[str] = []
    block, name, name_line = "a joint", [], None
    for tok, line in tokens.items:
        if line == name_line and tok not in ("{", "}"):   # a joint name (names may hold spaces)
            name.append(tok)
            continue
        if name_line is not None:
            block = f"joint {' '.join(name)!r}" if name else "a joint"
            name_line = None
        if tok in ("ROOT", "JOINT"):
            name, name_line = [], line
        elif tok == "End":
            block = "an End Site"
        elif tok == "{":
            open_blocks.append(block)
        elif tok == "}" and open_blocks:
            open_blocks.pop()
    if open_blocks or not any(tok == "{" for tok, _ in tokens.items):
        where = f" in {open_blocks[-1]}" if open_blocks else ""
        raise tokens.error(last, f"the file ends inside the hierarchy at line {last}{where} "
                                 "(unexpected end of hierarchy, no MOTION section: a truncated "
                                 "file?)")


def _skeleton(path: Path, joints: list[_Joint], ends) -> tuple[Skeleton, np.ndarray]:
    offsets = np.asarray([j.offset for j in joints], np.float64)
    try:
        return Skeleton.from_parents([j.parent for j in joints], offsets, [j.name for j in joints],
                                     ends)
    except SkeletonError as e:
        raise BVHError(f"{path}:{joints[0].line}: {e}") from None


def _to_animation(path: Path, joints: list[_Joint], ends, columns, values: np.ndarray,
                  frame_time: float) -> Animation:
    n, t = len(joints), values.shape[0]
    offsets = np.asarray([j.offset for j in joints], np.float64)
    quats = np.zeros((t, n, 4))
    quats[..., 0] = 1.0
    trans = np.broadcast_to(offsets, (t, n, 3)).copy()
    has_pos = np.zeros(n, bool)
    by_order: dict[str, list[tuple[int, list[int]]]] = {}
    for k, joint in enumerate(joints):
        channels = joint.channels or []
        rot_cols = [(columns[k] + i, a) for i, (kind, a) in enumerate(channels) if kind == "rotation"]
        pos_cols = [(columns[k] + i, a) for i, (kind, a) in enumerate(channels) if kind == "position"]
        if rot_cols:
            order = "".join("XYZ"[a] for _, a in rot_cols)
            by_order.setdefault(order, []).append((k, [col for col, _ in rot_cols]))
        if pos_cols:
            has_pos[k] = True
            for col, a in pos_cols:
                trans[:, k, a] = values[:, col]
    for order, items in by_order.items():  # one vectorised conversion per Euler order
        idx = np.asarray([k for k, _ in items])
        cols = np.asarray([cs for _, cs in items])  # (n_order, 3)
        quats[:, idx] = rot.euler_to_quat(values[:, cols], order, degrees=True)
    skel, order = _skeleton(path, joints, ends)
    local = trans[:, order] if has_pos[1:].any() else None
    return Animation(skel, quats[:, order], trans[:, 0], fps=_fps(frame_time),
                     local_translations=local, name=path.stem)


def _fps(frame_time: float) -> float:
    """1 / frame time, snapped to the nearest integer when the file rounded it (0.0333333 -> 30)."""
    fps = 1.0 / frame_time
    near = round(fps)
    return float(near) if near > 0 and abs(fps - near) <= 1e-5 * fps else fps


# ----------------------------------------------------------------------------- writing
def _fmt(v: float) -> str:
    s = f"{v:.9g}"
    return "0" if s == "-0" else s


def save_bvh(path: str | os.PathLike, animation: Animation, order: str | Sequence[str] = "ZXY",
             positions: str = "auto", layout: BVHLayout | None = None) -> None:
    """Writes an animation as BVH (atomically: temp file in the same folder + os.replace).

    Args:
      path: output file.
      animation: the clip; rotations are written as Euler angles in degrees.
      order: rotation channel order for every joint ("XYZ".."ZYX"), or one order per joint
        (BFS indexing). Ignored with `layout`.
      positions: "auto" (root 6 channels; other joints 6 when `local_translations` is set,
        else 3), "root" (only the root has position channels), or "all" (6 everywhere).
        Ignored with `layout`.
      layout: a `read_layout` result for the animation's skeleton (same names and parents):
        every joint gets exactly that CHANNELS list, in that order. Position channels carry
        `root_positions` (root) or the per-frame local translations (the rest OFFSET when
        `local_translations` is None); rotations use each joint's Euler order. Motion the layout
        has no channel for (e.g. rotation of a CHANNELS 0 joint) is dropped with a UserWarning.
    """
    skel = animation.skeleton
    j = skel.num_joints
    trans = animation.translations()  # (T, J, 3), root row = root positions
    if layout is not None:
        if layout.names != skel.names or layout.parents != tuple(int(p) for p in skel.parents):
            raise BVHError(f"{path}: the layout's skeleton ({len(layout.names)} joints) is not the "
                           f"animation's ({j} joints, same names and BFS parents needed)")
        chans = [list(c) for c in layout.channels]
        _warn_dropped(path, animation, layout, trans)
    else:
        orders = [order] * j if isinstance(order, str) else list(order)
        if len(orders) != j:
            raise BVHError(f"{path}: got {len(orders)} rotation orders for {j} joints")
        for o in orders:
            if o not in EULER_ORDERS:
                raise BVHError(f"{path}: unknown rotation order {o!r} (expected one of "
                               f"{', '.join(EULER_ORDERS)})")
        if positions not in ("auto", "root", "all"):
            raise BVHError(f"{path}: positions must be 'auto', 'root' or 'all', got {positions!r}")
        with_pos = np.zeros(j, bool)
        with_pos[0] = True
        if positions == "all" or (positions == "auto" and animation.local_translations is not None):
            with_pos[:] = True
        chans = [(["Xposition", "Yposition", "Zposition"] if with_pos[k] else [])
                 + [f"{a}rotation" for a in orders[k]] for k in range(j)]

    children = [[] for _ in range(j)]
    for k in range(1, j):
        children[skel.parents[k]].append(k)
    ends: dict[int, list] = {}
    for k, off in skel.end_sites:
        ends.setdefault(k, []).append(off)

    step = "\t" if layout is None else layout.indent
    out = ["HIERARCHY"]
    dfs = []
    # Explicit stack instead of recursion: chains of thousands of joints are fine.
    stack: list = [("open", 0, 0)]
    while stack:
        action, k, depth = stack.pop()
        pad = step * depth
        if action == "close":
            out.append(pad + "}")
            continue
        if action == "end":
            off = k
            out += [pad + "End Site", pad + "{",
                    f"{pad}{step}OFFSET {' '.join(_fmt(v) for v in off)}", pad + "}"]
            continue
        dfs.append(k)
        name = _BAD_NAME.sub("_", skel.names[k].strip()) or f"joint{k}"
        out.append(f"{pad}{'ROOT' if k == 0 else 'JOINT'} {name}")
        out.append(pad + "{")
        inner = pad + step
        out.append(f"{inner}OFFSET {' '.join(_fmt(v) for v in skel.offsets[k])}")
        out.append(f"{inner}CHANNELS {len(chans[k])}" + "".join(f" {c}" for c in chans[k]))
        # Pushed in reverse: children first (file order), then End Sites, then the brace.
        stack.append(("close", k, depth))
        for off in reversed(ends.get(k, [])):
            stack.append(("end", off, depth + 1))
        for c in reversed(children[k]):
            stack.append(("open", c, depth + 1))

    t = animation.num_frames
    blocks = []
    for k in dfs:
        kinds = [_CHANNELS[c] for c in chans[k]]
        rot_order = "".join("XYZ"[a] for kind, a in kinds if kind == "rotation")
        euler = (rot.quat_to_euler(animation.rotations[:, k], rot_order, degrees=True)
                 if rot_order else None)
        r = 0
        for kind, a in kinds:  # one column per channel, in the joint's channel order
            if kind == "position":
                blocks.append(trans[:, k, a:a + 1])
            else:
                blocks.append(euler[:, r:r + 1])
                r += 1
    data = np.concatenate(blocks, axis=1) if blocks else np.zeros((t, 0))
    out += ["MOTION", f"Frames: {t}", f"Frame Time: {_fmt(1.0 / animation.fps)}"]
    body = "\n".join(" ".join(_fmt(v) for v in row) for row in data)
    text = "\n".join(out) + "\n" + body + ("\n" if t else "")
    atomic_write_text(path, text)


def _warn_dropped(path, animation: Animation, layout: BVHLayout, trans: np.ndarray) -> None:
    """Warns about motion that `layout` has no channels for (it cannot be written)."""
    skel = animation.skeleton
    extent = max(float(np.abs(skel.rest_positions).max()), 1e-12)
    lost = []
    for k in range(skel.num_joints):
        if layout.rotation_order(k) is None:
            w = np.abs(rot.quat_normalize(animation.rotations[:, k])[:, 0])
            angle = 2.0 * np.degrees(np.arccos(np.clip(w, 0.0, 1.0))).max(initial=0.0)
            if angle > 1e-4:
                lost.append(f"{skel.names[k]!r} rotation (up to {angle:.3g} deg)")
        if not layout.has_position(k):
            moved = np.abs(trans[:, k] - skel.offsets[k]).max(initial=0.0)
            if moved > 1e-6 * extent:
                lost.append(f"{skel.names[k]!r} translation (up to {moved:.3g} from its OFFSET)")
    if lost:
        warnings.warn(f"{path}: the BVH layout has no channels for {len(lost)} motion part(s), "
                      f"not written: {', '.join(lost[:3])}" + (", ..." if len(lost) > 3 else ""),
                      UserWarning, stacklevel=3)
