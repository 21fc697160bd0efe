"""Parameter count and forward FLOPs of a TADiT config (`unimate model-info`, `cli.model_info`).

Params come from `jax.eval_shape` of init (nothing is allocated; the frozen text encoder is not
counted). FLOPs are XLA's cost analysis of one compiled forward at (B, T, J).
"""
from __future__ import annotations

import jax
import numpy as np

from unimate_jax.data.batch import joint_bucket
from unimate_jax.model.tadit import TADiT, example_inputs, param_shapes


def cost_flops(compiled) -> float:
    """FLOPs of a compiled XLA computation from its cost analysis (NaN when unavailable)."""
    cost = compiled.cost_analysis()
    return float((cost or {}).get("flops", float("nan")))


def forward_flops(model, params, inputs) -> float:
    """XLA-counted FLOPs of model.apply on `inputs` (params may be ShapeDtypeStructs)."""
    compiled = jax.jit(model.apply).lower({"params": params}, *inputs).compile()
    return cost_flops(compiled)


def model_info(config, batch: int = 1, frames: int | None = None, joints: int | None = None) -> dict:
    """dict(params=int, flops=float, batch, frames, joints) for config.model."""
    mc = config.model
    frames = int(frames or mc.num_frames)
    joints = joint_bucket(int(joints or min(mc.joint_buckets)), mc.joint_buckets)
    model = TADiT(mc)
    shapes = param_shapes(model)
    n = int(sum(int(np.prod(x.shape)) for x in jax.tree.leaves(shapes)))
    flops = forward_flops(model, shapes, example_inputs(mc, batch, frames, joints))
    return dict(params=n, flops=flops, batch=batch, frames=frames, joints=joints)
