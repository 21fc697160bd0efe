"""The zoo's scripted motions: functions that write a `Pose` track, and which family does which.

A script `fn(pose, rng, opts) -> info` draws its speed, amplitude and phase from `rng` and returns
what the captions need to say (`{"forward": True}` for a forward jump, the waving side, ...).
Motions are visibly what their captions say: `walk` translates the root along +z with alternating
leg steps, `turn_left` yaws the root counter-clockwise seen from above (positive rotation about
+y), `jump` lifts the root, `stand_still` keeps the root in place and only breathes.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from unimate_jax.data.zoo.gait import RUN_DUTY, WALK_DUTY, half_stride, step_legs
from unimate_jax.data.zoo.pose import FPS, Pose, ease, window
from unimate_jax.data.zoo.rigs import LEFT, RIGHT, Chain


def _arm_swing(p: Pose, phase_t, amp: float) -> None:
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))  # arms down from the T-pose
        p.turn(arm.joints[0], (-1.0, 0.0, 0.0), amp * np.sin(2 * np.pi * (phase_t + arm.phase)))


def _breathe(p: Pose, rng, amp=None, arms_down: bool = True) -> None:
    amp = amp if amp is not None else np.radians(rng.uniform(2.0, 4.0))
    f, ph = rng.uniform(0.3, 0.6), rng.uniform(0, 1)
    wave = amp * np.sin(2 * np.pi * (f * p.t + ph))
    chains = p.rig.group("spine") + p.rig.group("neck") + p.rig.group("tail") + p.rig.group("links")
    # Rigs without a spine (insects, spiders) breathe with the abdomen, so give it more swing.
    gain = 1.0 if p.rig.group("spine") or p.rig.group("neck") else 3.0
    for chain in chains:
        for k, j in enumerate(chain.joints):
            p.turn(j, (1.0, 0.0, 0.0), gain * wave * (0.5 + 0.5 * k / max(len(chain.joints), 1)))
    for group in ("wings", "fins", "antennae", "pincers"):
        for limb in p.rig.group(group):
            p.turn(limb.joints[0], limb.lift_axis, gain * wave * 0.8)
    # The whole body breathes too (rigs without a spine: insects, robots).
    p.turn(0, (1.0, 0.0, 0.0), 0.5 * wave)
    # Upward-only bob: the feet never go through the floor (which the grounding would undo).
    p.root[:, 1] += 0.015 * p.rig.size * (1 + np.sin(2 * np.pi * (f * p.t + ph + 0.25)))
    if arms_down:
        _arm_swing(p, np.zeros_like(p.t), 0.0)


def _chain_wave(p: Pose, chain: Chain, amp, freq, phase, k_step=0.7, axis=(0.0, 1.0, 0.0), grow=True):
    n = len(chain.joints)
    for k, j in enumerate(chain.joints):
        scale = (0.4 + 0.6 * (k + 1) / n) if grow else 1.0
        p.turn(j, axis, amp * scale * np.sin(2 * np.pi * (freq * p.t + phase) - k * k_step))


def _locomote(p: Pose, rng, speed_scale: float, run: bool) -> float:
    """walk / run: planted-foot gait + root moving along +z at the speed the steps are matched to."""
    amp = np.radians(rng.uniform(22, 32) * (1.3 if run else 1.0))
    freq = rng.uniform(0.9, 1.3) * speed_scale * (1.6 if run else 1.0)
    phase = rng.uniform(0, 1)
    ph = freq * p.t + phase
    speed = step_legs(p, freq, phase, half_stride(p.rig, amp), lift=0.9 if run else 0.6,
                  duty=RUN_DUTY if run else WALK_DUTY)
    _arm_swing(p, ph, amp * 0.8)
    p.root[:, 2] += speed * p.t
    # A runner leans forward, unless its legs hang from the spine (a quadruped's front legs).
    parents = p.rig.skeleton.parents
    if run and all(parents[leg.joints[0]] == 0 for leg in p.rig.group("legs")):
        for spine in p.rig.group("spine"):
            p.turn(spine.joints[0], (1.0, 0.0, 0.0), np.full_like(p.t, np.radians(10)))
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, np.radians(6), 2 * freq, phase)
    return speed


def _walk(p, rng, opts):
    return {"speed": _locomote(p, rng, opts.get("speed", 1.0), run=False)}


def _run(p, rng, opts):
    return {"speed": _locomote(p, rng, opts.get("speed", 1.0), run=True)}


def _turn(direction: int):
    def motion(p: Pose, rng, opts):
        total = np.radians(rng.uniform(60, 150)) * direction  # + = counter-clockwise from above
        start, end = rng.uniform(0.0, 0.15), rng.uniform(0.75, 1.0)
        psi = total * window(p.u, start, end)
        p.yaw_root(psi)
        freq, amp = rng.uniform(0.9, 1.3), np.radians(rng.uniform(10, 18))
        # A little forward drift along the current heading; snakes and fish bend into the turn.
        v = 0.15 * p.rig.size * rng.uniform(0.5, 1.0)
        if p.rig.group("legs"):  # short steps matched to the drift
            step_legs(p, freq, 0.0, v * WALK_DUTY / (2 * freq))
            _arm_swing(p, freq * p.t, amp * 0.6)
        dpsi = np.gradient(psi, p.t) if len(p.t) > 1 else np.zeros_like(psi)
        heading = np.stack([np.sin(psi), np.zeros_like(psi), np.cos(psi)], -1)
        p.root += np.cumsum(heading * v / FPS, axis=0) - heading[:1] * v / FPS
        for chain in p.rig.group("body_back") + (p.rig.group("tail") if p.rig.family == "fish" else ()):
            for j in chain.joints:
                p.turn(j, (0.0, 1.0, 0.0), -0.15 * dpsi / max(len(chain.joints), 1))
        if p.rig.family == "fish":
            _chain_wave(p, p.rig.group("tail")[0], np.radians(10), 1.5, rng.uniform(0, 1))
        return {"angle": float(np.degrees(total))}
    return motion


def _jump(p: Pose, rng, opts):
    forward = rng.random() < 0.5
    height = p.rig.size * rng.uniform(0.3, 0.6)
    dist = p.rig.size * rng.uniform(0.6, 1.2) if forward else 0.0
    a, b = rng.uniform(0.2, 0.3), rng.uniform(0.6, 0.7)
    crouch = window(p.u, 0.0, a) * (1 - window(p.u, a, a + 0.05)) + window(p.u, b, b + 0.05) * (1 - window(p.u, b + 0.1, 1.0))
    s = np.clip((p.u - a) / (b - a), 0.0, 1.0)
    drop = 0.2 * p.rig.size if p.rig.group("legs") else 0.0  # legless rigs crouch with their links
    p.root[:, 1] += height * 4 * s * (1 - s) - drop * crouch
    p.root[:, 2] += dist * ease(s)
    bend = np.radians(35) * crouch
    for leg in p.rig.group("legs"):
        if leg.upright:
            p.turn(leg.joints[0], leg.swing_axis, bend)
            if len(leg.joints) > 1:
                p.turn(leg.joints[1], leg.swing_axis, -2 * bend)
            if len(leg.joints) > 2:
                p.turn(leg.joints[2], leg.swing_axis, bend)
        else:
            p.turn(leg.joints[0], leg.lift_axis, bend)
    for link in p.rig.group("links"):  # the lamp compresses its arm before the hop
        p.turn(link.joints[0], (1.0, 0.0, 0.0), bend)
        p.turn(link.joints[1], (1.0, 0.0, 0.0), -1.5 * bend)
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, -1.2 + 1.6 * (s > 0) * np.sin(np.pi * s))
    return {"height": height, "forward": forward}


def _stand_still(p, rng, opts):
    _breathe(p, rng)
    return {}


def _lie_down(p: Pose, rng, opts):
    end = rng.uniform(0.55, 0.8)
    s = window(p.u, 0.05, end)
    if p.rig.family == "biped":
        # Sit back, then lie on the back: the root pitches -90 degrees about +x and drops.
        p.turn(0, (1.0, 0.0, 0.0), -np.radians(88) * window(p.u, 0.3, end))
        p.root[:, 1] = p.rig.height * (1 - s) + 0.12 * p.rig.height * s
        for leg in p.rig.group("legs"):
            knee = np.sin(np.pi * s) * np.radians(70)
            p.turn(leg.joints[0], leg.swing_axis, knee)
            p.turn(leg.joints[1], leg.swing_axis, -1.5 * knee)
        _arm_swing(p, np.zeros_like(p.t), 0.0)
    else:
        p.root[:, 1] = p.rig.height * (1 - 0.65 * s)
        for leg in p.rig.group("legs"):
            if leg.upright:  # fold the legs under the body
                p.turn(leg.joints[0], leg.swing_axis, np.radians(80) * s)
                p.turn(leg.joints[1], leg.swing_axis, -np.radians(160) * s)
            else:
                p.turn(leg.joints[0], leg.lift_axis, np.radians(40) * s)
        for neck in p.rig.group("neck"):
            p.turn(neck.joints[0], (1.0, 0.0, 0.0), np.radians(25) * s)
    return {}


def _wave(p: Pose, rng, opts):
    side = LEFT if rng.random() < 0.5 else RIGHT
    freq = rng.uniform(1.2, 2.2)
    for arm in p.rig.group("arms"):
        if arm.side == side:
            up = window(p.u, 0.0, 0.2) * (1 - window(p.u, 0.85, 1.0))
            upper = rng.uniform(40, 60)
            p.turn(arm.joints[0], arm.lift_axis, np.radians(upper) * up)
            p.turn(arm.joints[1], arm.lift_axis, np.radians(90 - upper) * up)  # forearm upright
            p.turn(arm.joints[1], (0.0, 0.0, 1.0), np.radians(rng.uniform(20, 35)) * up
                   * np.sin(2 * np.pi * freq * p.t))
        else:
            p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))
    _breathe(p, rng, amp=np.radians(1.0), arms_down=False)
    return {"side": "left" if side == LEFT else "right"}


def _wag_tail(p: Pose, rng, opts):
    freq, amp = rng.uniform(1.5, 3.0), np.radians(rng.uniform(15, 30))
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, amp, freq, rng.uniform(0, 1), k_step=0.5)
    for arm in p.rig.group("arms"):
        p.turn(arm.joints[0], arm.lift_axis, np.full_like(p.t, -1.2))
    return {}


def _flap_wings(p: Pose, rng, opts):
    freq, amp = rng.uniform(2.0, 4.0), np.radians(rng.uniform(35, 60))
    rise = rng.random() < 0.5
    for wing in p.rig.group("wings"):
        for k, j in enumerate(wing.joints):
            p.turn(j, wing.lift_axis, amp * (1.0 if k == 0 else 0.4) * np.sin(2 * np.pi * freq * p.t - 0.6 * k))
    if rise:
        p.root[:, 1] += p.rig.size * rng.uniform(0.8, 1.6) * ease(p.u)
    return {"rise": rise}


def _slither(p: Pose, rng, opts):
    freq, amp = rng.uniform(0.8, 1.6), np.radians(rng.uniform(12, 22))
    phase = rng.uniform(0, 1)
    # Curvature wave travelling from head to tail; the chains meet at the root.
    front, back = p.rig.group("body_front")[0], p.rig.group("body_back")[0]
    n_front = len(front.joints)
    for k, j in enumerate(front.joints):
        s_from_head = n_front - k
        p.turn(j, (0.0, 1.0, 0.0), -amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * s_from_head))
    for k, j in enumerate(back.joints):
        p.turn(j, (0.0, 1.0, 0.0), amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * (n_front + 1 + k)))
    p.yaw_root(0.3 * amp * np.sin(2 * np.pi * (freq * p.t + phase) - 0.8 * n_front))
    speed = p.rig.size * rng.uniform(0.1, 0.25)
    p.root[:, 2] += speed * p.t
    return {"speed": speed}


def _swim(p: Pose, rng, opts):
    freq, amp = rng.uniform(1.0, 2.5), np.radians(rng.uniform(12, 25))
    phase = rng.uniform(0, 1)
    for tail in p.rig.group("tail"):
        _chain_wave(p, tail, amp, freq, phase, k_step=0.6)
    p.yaw_root(0.25 * amp * np.sin(2 * np.pi * (freq * p.t + phase) + np.pi))
    for fin in p.rig.group("fins"):
        p.turn(fin.joints[0], fin.lift_axis, np.radians(20) * np.sin(2 * np.pi * (freq * p.t + fin.phase)))
    speed = p.rig.size * rng.uniform(0.4, 0.9) * freq / 1.5
    p.root[:, 2] += speed * p.t
    return {"speed": speed}


def _strike_forward(p: Pose, rng, opts):
    a = rng.uniform(0.25, 0.4)
    b = a + rng.uniform(0.1, 0.15)
    coil = window(p.u, 0.0, a) * (1 - window(p.u, a, b))
    lunge = window(p.u, a, b) * (1 - window(p.u, b + 0.1, 1.0))
    if p.rig.family == "snake":
        front = p.rig.group("body_front")[0]
        for k, j in enumerate(front.joints[-4:]):
            p.turn(j, (1.0, 0.0, 0.0), -np.radians(25) * coil * (1 if k % 2 == 0 else -0.6))
        p.root[:, 2] += p.rig.size * rng.uniform(0.1, 0.2) * lunge
    for pincer in p.rig.group("pincers"):
        p.turn(pincer.joints[0], pincer.lift_axis, np.radians(30) * coil)
        p.turn(pincer.joints[0], (0.0, 1.0, 0.0) if pincer.side == RIGHT else (0.0, -1.0, 0.0),
               np.radians(30) * lunge)
        p.turn(pincer.joints[-1], (0.0, 1.0, 0.0), np.radians(25) * pincer.side * np.abs(np.sin(np.pi * lunge)))
        p.root[:, 2] += p.rig.size * 0.05 * lunge / len(p.rig.group("pincers"))
    return {}


def _rotate_base(p: Pose, rng, opts):
    direction = 1 if rng.random() < 0.5 else -1
    total = np.radians(rng.uniform(60, 180)) * direction
    p.yaw_root(total * window(p.u, rng.uniform(0, 0.2), rng.uniform(0.7, 1.0)))
    for link in p.rig.group("links")[:1]:
        p.turn(link.joints[1], (1.0, 0.0, 0.0), np.full_like(p.t, np.radians(rng.uniform(5, 20))))
    return {"angle": float(np.degrees(total))}


def _pick_and_place(p: Pose, rng, opts):
    direction = 1 if rng.random() < 0.5 else -1
    links = p.rig.group("links")[0]
    reach = np.radians(rng.uniform(15, 25))
    down = (window(p.u, 0.0, 0.15) * (1 - window(p.u, 0.25, 0.4))
            + window(p.u, 0.6, 0.75) * (1 - window(p.u, 0.85, 1.0)))
    p.turn(links.joints[0], (1.0, 0.0, 0.0), reach * down)
    p.turn(links.joints[1], (1.0, 0.0, 0.0), 0.6 * reach * down)
    closed = window(p.u, 0.15, 0.22) * (1 - window(p.u, 0.75, 0.82))
    for g in p.rig.group("gripper"):
        p.turn(g.joints[0], (0.0, 1.0, 0.0), -g.side * np.radians(25) * closed)
    p.yaw_root(direction * np.radians(rng.uniform(60, 120)) * window(p.u, 0.35, 0.6))
    return {"direction": direction}


# Motion name -> script, in the order of `clips.MOTIONS`.
SCRIPTS: dict[str, Callable] = {
    "walk": _walk,
    "run": _run,
    "turn_left": _turn(1),
    "turn_right": _turn(-1),
    "jump": _jump,
    "stand_still": _stand_still,
    "lie_down": _lie_down,
    "wave": _wave,
    "wag_tail": _wag_tail,
    "flap_wings": _flap_wings,
    "slither": _slither,
    "swim": _swim,
    "strike_forward": _strike_forward,
    "rotate_base": _rotate_base,
    "pick_and_place": _pick_and_place,
}

FAMILY_MOTIONS: dict[str, tuple[str, ...]] = {
    "biped": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still", "lie_down", "wave"),
    "quadruped": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still", "lie_down", "wag_tail"),
    "hexapod": ("walk", "run", "turn_left", "turn_right", "stand_still"),
    "spider": ("walk", "run", "turn_left", "turn_right", "jump", "stand_still"),
    "crab": ("walk", "turn_left", "turn_right", "stand_still", "strike_forward"),
    "snake": ("slither", "turn_left", "turn_right", "strike_forward", "stand_still"),
    "fish": ("swim", "turn_left", "turn_right", "stand_still"),
    "bird": ("walk", "jump", "flap_wings", "turn_left", "turn_right", "stand_still", "wag_tail"),
    "robot_arm": ("rotate_base", "pick_and_place"),
    "desk_lamp": ("rotate_base", "jump"),
}
