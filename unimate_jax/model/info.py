"""Parameter count and forward FLOPs of a TADiT config (`unimate model-info`).

Params come from `jax.eval_shape` of init (nothing is allocated; the frozen text encoder is not
counted). FLOPs are XLA's cost analysis of one compiled forward at (B, T, J).
"""
from __future__ import annotations

import argparse
import json
import sys

import jax
import numpy as np


def cost_flops(compiled) -> float:
    """FLOPs of a compiled XLA computation from its cost analysis (NaN when unavailable)."""
    cost = compiled.cost_analysis()
    if isinstance(cost, (list, tuple)):  # older jax returned one dict per device program
        cost = cost[0] if cost else {}
    return float((cost or {}).get("flops", float("nan")))


def forward_flops(model, params, inputs) -> float:
    """XLA-counted FLOPs of model.apply on `inputs` (params may be ShapeDtypeStructs)."""
    compiled = jax.jit(model.apply).lower({"params": params}, *inputs).compile()
    return cost_flops(compiled)


def model_info(config, batch: int = 1, frames: int | None = None, joints: int | None = None) -> dict:
    """dict(params=int, flops=float, batch, frames, joints) for config.model."""
    from unimate_jax.data.batch import joint_bucket
    from unimate_jax.model.tadit import TADiT, example_inputs, param_shapes

    mc = config.model
    frames = int(frames or mc.num_frames)
    joints = joint_bucket(int(joints or min(mc.joint_buckets)), mc.joint_buckets)
    model = TADiT(mc)
    shapes = param_shapes(model)
    n = int(sum(int(np.prod(x.shape)) for x in jax.tree.leaves(shapes)))
    flops = forward_flops(model, shapes, example_inputs(mc, batch, frames, joints))
    return dict(params=n, flops=flops, batch=batch, frames=frames, joints=joints)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="unimate model-info", description=__doc__.splitlines()[0])
    p.add_argument("--config", required=True, help="configs/X.py[:variant,...]")
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--frames", type=int, default=None, help="default: config.model.num_frames")
    p.add_argument("--joints", type=int, default=None, help="padded up to a joint bucket")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    from unimate_jax.config_loading import load_config

    info = model_info(load_config(args.config), args.batch, args.frames, args.joints)
    if args.json:
        print(json.dumps(info))
    else:
        print(f"params: {info['params']:,} ({info['params'] / 1e6:.2f} M)")
        print(f"forward FLOPs at B={info['batch']}, T={info['frames']}, J={info['joints']}: "
              f"{info['flops'] / 1e9:.2f} GFLOP")
    return 0


if __name__ == "__main__":
    sys.exit(main())
