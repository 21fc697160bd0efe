"""The pose track a motion script writes: per-joint rotations and the root trajectory, and easing curves."""
from __future__ import annotations

import numpy as np

from unimate_jax import kinematics
from unimate_jax import rotations as rot
from unimate_jax.animation import Animation
from unimate_jax.data.zoo.rigs import ZooRig

FPS = 30.0


class Pose:
    """Accumulates per-joint rotations (T, J, 4) and the root trajectory (T, 3) of one clip."""

    def __init__(self, rig: ZooRig, frames: int):
        self.rig = rig
        self.t = np.arange(frames) / FPS
        self.u = np.arange(frames) / max(frames - 1, 1)  # normalised time in [0, 1]
        self.rot = np.zeros((frames, rig.skeleton.num_joints, 4))
        self.rot[..., 0] = 1.0
        self.root = np.broadcast_to(rig.skeleton.offsets[0], (frames, 3)).copy()

    def turn(self, joint: int, axis, angle) -> None:
        """Applies a rotation of `angle(T,)` radians about `axis` after the existing ones."""
        angle = np.broadcast_to(np.asarray(angle, np.float64), self.t.shape)
        q = rot.axis_angle_to_quat(np.asarray(axis, np.float64)[None] * angle[:, None])
        self.rot[:, joint] = rot.quat_mul(q, self.rot[:, joint])

    def yaw_root(self, psi) -> None:
        self.turn(0, (0.0, 1.0, 0.0), psi)

    def animation(self, name: str) -> Animation:
        anim = Animation(self.rig.skeleton, rot.quat_normalize(self.rot), self.root, FPS, name=name)
        if self.rig.family == "robot_arm":
            return anim  # bolted to the floor
        # Scripted poses (crouches, lying down) may dip below the floor: lift those frames so the
        # lowest joint touches y = 0; frames already above it (flight phases) are untouched.
        low = kinematics.world_positions(anim)[..., 1].min(axis=1)
        root = self.root.copy()
        root[:, 1] += np.maximum(0.0, -low)
        return anim.replace(root_positions=root)


def ease(x):
    """Smoothstep on [0, 1] (clipped)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def window(u, a, b):
    """0 before `a`, 1 after `b`, smoothstep between."""
    return ease((u - a) / max(b - a, 1e-9))


def smootherstep(x):
    """Smootherstep on [0, 1] (clipped): zero velocity and acceleration at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)
