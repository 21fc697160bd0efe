"""`unimate model-info`: parameter count and forward FLOPs of a model config (`model.info`)."""
from __future__ import annotations

import argparse
import json

from unimate_jax.config_loading import load_config
from unimate_jax.model.info import model_info


def main(argv=None) -> int:
    """`unimate model-info --config C [--batch B] [--frames T] [--joints J] [--json]`."""
    p = argparse.ArgumentParser(prog="unimate model-info",
                                description="Parameter count and forward FLOPs of a TADiT config (`unimate model-info`).")
    p.add_argument("--config", required=True, help="configs/X.py[:variant,...]")
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--frames", type=int, default=None, help="default: config.model.num_frames")
    p.add_argument("--joints", type=int, default=None,
                   help="joints of the rig (default: the smallest joint bucket); the model runs "
                        "on the next joint bucket up (config.model.joint_buckets, e.g. 41 joints "
                        "-> 48), so the FLOPs are the bucket's")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    info = model_info(load_config(args.config), args.batch, args.frames, args.joints)
    if args.joints is not None:
        info["requested_joints"] = args.joints
    if args.json:
        print(json.dumps(info))
    else:
        print(f"params: {info['params']:,} ({info['params'] / 1e6:.2f} M)")
        print(f"forward FLOPs at B={info['batch']}, T={info['frames']}, J={info['joints']}: "
              f"{info['flops'] / 1e9:.2f} GFLOP")
        if args.joints is not None and args.joints != info["joints"]:
            print(f"joints: {args.joints} requested, padded up to joint bucket {info['joints']} "
                  "(the model runs every rig on its bucket; the padding joints are masked)")
    return 0
