#!/usr/bin/env python
"""The official PyTorch sampler against ours on the same weights of the full released v2 model.

Builds the official `uniml3d_f60_v2` denoiser (10 blocks, the released widths, 74.1 M
parameters) from the official code at `--official-src` (a copy outside this repository, see
tests/data/official/make_fixtures.py for the scratch dependencies), fills it with random
weights, writes them as an official experiment folder in a temporary directory and converts
that folder with `unimate_jax.official.convert`, so both sides run the same weights. The rig is
a random valid tree of `--joints` joints (default 41) padded to the config's 71 slots, with
random name / caption embeddings. Both sides use the official sampler semantics (CFG 3, flow
times linspace(0, 1, 50)). Prints, for the official code (float32, and a bfloat16 forward if
it runs) and ours (float32 and bfloat16):

  - the forward at batch 2;
  - one 50-step Euler clip (batch 1 with CFG: 49 guided velocity evaluations; `--quick` times
    `--quick-steps` steps and scales to 49, said in the output); ours integrates only the slots
    up to the rig's joint count (`solver.default_slot_multiple`: exact on CPU, 41 of
    71 here; the valid joints do not depend on the padded ones), the official every slot; the
    forward rows run every slot on both sides; `compile_seconds`, what compiling our sampler
    took;
  - per Euler row, `step_over_forward_b2`: seconds per guided evaluation over the same side's
    batch-2 forward (about 1: a guided step is that forward plus elementwise work);
  - one dopri5 clip at the official tolerances (atol 1e-6, rtol 1e-3) with its number of
    guided evaluations (`nfe`) (`--skip-dopri5` leaves it out; `--skip-torch-bf16` the
    official bf16 forward);
  - each time also as a multiple of this machine's dense-matmul time: seconds x the f32 (or
    bf16) matmul rate measured just before and after it, in GFLOP (`matmul-GFLOP`), the figure
    that compares across machines; the official/ours ratio per row;
  - the largest difference of our forward from the official one (relative to its largest
    magnitude), as a check that both ran the same model.

  PYTHONPATH=/tmp/pydeps python benchmarks/bench_official.py --official-src /tmp/UniMate --quick
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import tempfile
import time

import numpy as np

from common import matmul_flops_per_s  # benchmarks/ is on sys.path when run

ROOT = pathlib.Path(__file__).resolve().parents[1]
FAMILY = "uniml3d_f60_v2"
CFG_SCALE = 3.0
GRID = 50


def _fixtures():
    """tests/data/official/make_fixtures.py: the official-model builders shared with the fixtures."""
    sys.path.insert(0, str(ROOT / "tests" / "data" / "official"))
    import make_fixtures
    return make_fixtures


def rate(dtype: str) -> float:
    return max(matmul_flops_per_s(sizes=(1024, 2048), repeats=3, dtype=dtype).values())


def timed(fn, dtype: str = "float32"):
    """(result, seconds, mean of the matmul rate just before and just after)."""
    before = rate(dtype)
    t0 = time.perf_counter()
    out = fn()
    s = time.perf_counter() - t0
    return out, s, (before + rate(dtype)) / 2


def torch_matmul_rate(n: int = 2048, repeats: int = 3) -> float:
    import torch

    a = torch.randn(n, n)
    a @ a
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n ** 3 / best


def setup(args, mf, off, tmp: pathlib.Path):
    """Official model (random weights), its converted copy, and the batch-2 inputs."""
    import torch

    cfg = mf.released_config(FAMILY)
    torch.manual_seed(args.seed)
    model = mf.build_model(off, cfg)
    mf.randomize_(model, torch.Generator().manual_seed(args.seed))
    model.eval()
    ema = off["ema"](parameters=model.parameters(), decay=0.9999, use_ema_warmup=True)
    exp = tmp / FAMILY
    (exp / "checkpoints").mkdir(parents=True)
    (exp / "config.json").write_text(json.dumps(cfg, indent=2))
    rng = np.random.default_rng(args.seed)
    np.save(exp / "dataset_stats.npy", mf.random_stats(cfg, rng), allow_pickle=True)
    torch.save({"model_state_dict": model.state_dict(), "ema_state_dict": ema.state_dict()},
               exp / "checkpoints" / "checkpoint_step_100000.pt")
    from unimate_jax.official import convert, model_file

    ours = model_file.load(convert.convert(exp, tmp / "model.npz"))
    inputs, cond = mf.make_batch(off, cfg, {"rigs": (args.joints, args.joints), "chain_rig": None}, rng)
    return cfg, model, ours, inputs, cond


def run(args) -> dict:
    import torch

    mf = _fixtures()
    off = mf.import_official(pathlib.Path(args.official_src).resolve())
    threads = args.threads or os.cpu_count()
    torch.set_num_threads(threads)
    res = {"family": FAMILY, "joints": args.joints, "torch_threads": threads,
           "quick": bool(args.quick), "torch": torch.__version__}
    with tempfile.TemporaryDirectory() as tmp:
        cfg, tmodel, ours, inputs, cond = setup(args, mf, off, pathlib.Path(tmp))
    res["parameters"] = sum(p.numel() for p in tmodel.parameters())
    res["slots"] = cfg["dataset"]["max_joints"]
    res["matmul_f32_start"], res["matmul_bf16_start"] = rate("float32"), rate("bfloat16")
    res["torch_matmul_f32"] = torch_matmul_rate()
    print(json.dumps({k: res[k] for k in ("parameters", "slots", "joints", "matmul_f32_start",
                                          "matmul_bf16_start", "torch_matmul_f32")}), flush=True)

    tc = {k: torch.from_numpy(v) for k, v in cond.items()}
    tc1 = {k: v[:1] for k, v in tc.items()}
    x, t = torch.from_numpy(inputs["x"]), torch.from_numpy(inputs["timesteps"])
    noise1 = torch.from_numpy(inputs["noise"][:1])
    tr = off["transport"]
    sampler = tr.Sampler(tr.Transport(model_type=tr.ModelType.VELOCITY, path_type=tr.PathType.LINEAR,
                                      loss_type=tr.WeightType.NONE, train_eps=0, sample_eps=0))
    guided = off["cfg_wrapper"](tmodel, cfg_scale=CFG_SCALE)
    euler_steps = args.quick_steps if args.quick else GRID - 1
    skip_dopri5 = args.skip_dopri5
    scale = (GRID - 1) / euler_steps
    rows = {}

    def record(name, seconds, matmul, **extra):
        rows[name] = dict(seconds=seconds, matmul_rate=matmul, matmul_gflop=seconds * matmul / 1e9, **extra)
        print(name, json.dumps(rows[name]), flush=True)

    # --- official, float32 ---
    with torch.no_grad():
        ref, s, r = timed(lambda: tmodel(x, t, tc))
        record("official_f32.forward_b2", s, r)
        _, s, r = timed(lambda: sampler.sample_ode(sampling_method="euler", num_steps=euler_steps + 1)(
            noise1, guided, cond=tc1)[-1])
        record("official_f32.euler_clip", s * scale, r, steps_timed=euler_steps,
               seconds_per_evaluation=s / euler_steps)
        calls = []
        hook = tmodel.register_forward_pre_hook(lambda m, a: calls.append(float(a[1][0])))
        if not skip_dopri5:
            _, s, r = timed(lambda: sampler.sample_ode()(noise1, guided, cond=tc1)[-1])
            record("official_f32.dopri5_clip", s, r, nfe=len(calls) // 2, t_max=max(calls))
        hook.remove()
        if args.skip_torch_bf16:
            res["official_bf16"] = "not run (--skip-torch-bf16)"
        else:
            try:
                tb = {k: (v.to(torch.bfloat16) if v.is_floating_point() else v) for k, v in tc.items()}
                mb = tmodel.to(torch.bfloat16)
                _, s, r = timed(lambda: mb(x.to(torch.bfloat16), t.to(torch.bfloat16), tb), "bfloat16")
                record("official_bf16.forward_b2", s, r)
            except Exception as e:  # the official code is not written for a bf16 model on every path
                res["official_bf16"] = f"failed: {type(e).__name__}: {e}"[:300]
                print("official bf16 forward", res["official_bf16"], flush=True)
            tmodel.to(torch.float32)
    ref = ref.numpy()

    # --- ours ---
    from unimate_jax.official import forward as official_forward
    from unimate_jax.official.sample import sample as official_sample

    cond1 = {k: v[:1] for k, v in cond.items()}
    for dtype in ("float32", "bfloat16"):
        model = ours
        if dtype != "float32":
            import dataclasses

            config = ours.config.copy_and_resolve_references()
            config.model.dtype = dtype
            model = dataclasses.replace(ours, config=config)
        tag = "ours_" + ("f32" if dtype == "float32" else "bf16")
        official_forward(model, inputs["x"], inputs["timesteps"], cond)          # compile
        out, s, r = timed(lambda: official_forward(model, inputs["x"], inputs["timesteps"], cond), dtype)
        err = float(np.abs(out - ref).max() / np.abs(ref).max())
        record(f"{tag}.forward_b2", s, r, max_rel_diff_to_official=err)
        sample = lambda n: official_sample(model, cond1, inputs["noise"][:1], CFG_SCALE, "euler",
                                           num_steps=n, return_info=True)
        t0 = time.perf_counter()
        sample(euler_steps + 1)                                                     # compile
        first = time.perf_counter() - t0
        (_, info), s, r = timed(lambda: sample(euler_steps + 1), dtype)
        # Euler integrates the slots up to the rig's joints (official.sample's
        # default_slot_multiple); compile_seconds: the first call's time over the timed one's,
        # what a new slot count costs.
        record(f"{tag}.euler_clip", s * scale, r, steps_timed=euler_steps,
               seconds_per_evaluation=s / euler_steps, slots=info["slots"],
               compile_seconds=first - s)
        if not skip_dopri5:
            dop = lambda: official_sample(model, cond1, inputs["noise"][:1], CFG_SCALE, "dopri5",
                                          num_steps=GRID, return_info=True)
            dop()                                                                   # compile
            (_, info), s, r = timed(dop, dtype)
            record(f"{tag}.dopri5_clip", s, r, nfe=info["nfe"], accepted=info["accepted"],
                   rejected=info["rejected"])
    # A guided step is one batch-2 forward plus elementwise work: a ratio well above 1 means
    # the sampler adds work per step (or, in single timings, that the machine's load moved).
    for tag in ("official_f32", "ours_f32", "ours_bf16"):
        fwd, clip = rows.get(f"{tag}.forward_b2"), rows.get(f"{tag}.euler_clip")
        if fwd and clip:
            clip["step_over_forward_b2"] = clip["seconds_per_evaluation"] / fwd["seconds"]
    for what in ("forward_b2", "euler_clip", "dopri5_clip"):
        base = rows.get(f"official_f32.{what}")
        for tag in ("ours_f32", "ours_bf16"):
            row = rows.get(f"{tag}.{what}")
            if base and row:
                row["official_over_ours_seconds"] = base["seconds"] / row["seconds"]
                row["official_over_ours_matmul_gflop"] = base["matmul_gflop"] / row["matmul_gflop"]
    res["rows"] = rows
    return res


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--official-src", required=True, help="root of a copy of the official UniMate tree")
    p.add_argument("--joints", type=int, default=41)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0, help="torch threads (default: every core)")
    p.add_argument("--quick", action="store_true",
                   help="time --quick-steps Euler steps and scale to 49")
    p.add_argument("--quick-steps", type=int, default=1)
    p.add_argument("--skip-dopri5", action="store_true", help="no dopri5 clips")
    p.add_argument("--skip-torch-bf16", action="store_true", help="no official bf16 forward")
    p.add_argument("--json", type=pathlib.Path, help="also write the results here")
    args = p.parse_args()
    res = run(args)
    print("\n| run | seconds | matmul-GFLOP | official / ours (s) | official / ours (matmul-GFLOP) | nfe |")
    print("|---|---|---|---|---|---|")
    fmt = lambda v: "" if v is None else f"{v:.2f}"
    for name, row in res["rows"].items():
        print(f"| {name} | {row['seconds']:.2f} | {row['matmul_gflop']:.0f} | "
              f"{fmt(row.get('official_over_ours_seconds'))} | "
              f"{fmt(row.get('official_over_ours_matmul_gflop'))} | {row.get('nfe', '')} |")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
