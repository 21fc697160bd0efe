"""Generate the official-parity fixtures in tests/data/official/ by running the official PyTorch code.

The official UniMate code (GitHub Friedrich-M/UniMate, commit
0dd8855f858db114b8d33aaedcf0e9d6e15ba4da) is never part of this repository. Keep a copy of
that commit's tree outside the repository (at least ``unimate/models/denoiser``,
``unimate/models/flow``, ``unimate/models/diffusion/nn.py``, ``unimate/models/text_encoder``,
``unimate/inference/generate.py``, ``unimate/training/ema.py``, ``unimate/utils/{logger,
geo_utils,rotation_conversions,topology_utils}.py`` and the ``__init__.py`` files) and pass
its root as ``--official-src``. The official modules import ``torch``, ``torchdiffeq``,
``einops``, ``rich``, ``transformers`` and ``torch_geometric``; the ones the project's
``.venv`` lacks go into a scratch target outside the repository, e.g.
``.venv/bin/pip install --target /tmp/pydeps --no-deps einops torch_geometric xxhash requests
urllib3 certifi`` and then ``PYTHONPATH=/tmp/pydeps``.

Command used for the committed data (torch 2.13.0+cpu, torchdiffeq 0.2.5, numpy 2.4.6):

    PYTHONPATH=/work/scratch/pydeps .venv/bin/python tests/data/official/make_fixtures.py \
        --official-src /work/scratch/official/UniMate --seed 0

Output, per family F (the four released families, shrunk in width, blocks and joint slots):

* ``F/config.json``: the released config.json of that family with the widths, block count,
  head count, joint slots and depth cap replaced (every other field as released, including the
  ``dataset.sampler_dataset_alpha`` key that the 0dd8855 schema lacks where the release has it);
* ``F/dataset_stats.npy``: the official stats file, ``np.save`` of a dict
  ``{dataset_type: {"mean_root", "std_root", "mean_local", "std_local"}}`` of (12,) float32
  arrays for every dataset type in ``dataset.dataset_list`` (random values, std > 0);
* ``F/checkpoints/checkpoint_step_100000.pt``: ``{"model_state_dict": raw weights,
  "ema_state_dict": EMAModel.state_dict()}``, the two entries the official trainer saves and
  the official loader reads; every parameter is random (including those the official init
  zeroes), the EMA shadow (a list in ``parameters()`` order, shared modules once) is the raw
  weights plus small noise;
* ``F.npz``: inputs ``x``, ``timesteps``, ``noise`` (float32), ``parents`` (B, J) int64
  (-1 for the root and for padded slots), ``cond.<name>`` for every tensor the official
  collate puts in the cond dict that the denoiser or the stats use (``motion_length``,
  ``n_joints``, ``tpos_first_frame``, ``tpos_first_frame_parents``, ``joint_depths``,
  ``joint_relations``, ``graph_dist``, ``spectral_feats``, ``joint_names_emb``,
  ``caption_emb``, ``caption_tokens``, ``caption_mask``, ``mean``, ``std``); outputs with
  the EMA weights: ``forward``, ``forward_force_mask``, ``euler`` (torchdiffeq "euler" on the
  official 50-point grid, CFG 3), ``euler_cfg1`` (cfg 1: the official unconditional wrapper,
  ``force_mask=True``), ``dopri5`` (official defaults atol 1e-6, rtol 1e-3, CFG 3),
  ``dopri5_tight`` (atol 1e-8, rtol 1e-6); with the raw weights: ``forward_raw``; counters:
  ``euler_nfe``, ``dopri5_nfe``, ``dopri5_tight_nfe`` (guided velocity evaluations; each is
  two denoiser calls at cfg > 1), ``dopri5_ts`` / ``dopri5_tight_ts`` (the flow time of every
  evaluation, in call order).

The batch holds two rigs (B=2) with different joint counts below the slot count, random valid
trees, relations / hop distances / Laplacian eigenvectors computed with the official
``topology_utils``, random 768-wide name and caption embeddings; the second sample has an
empty caption, represented the way the official collate represents a caption-less sample
(zero pooled vector, zero tokens, only token 0 valid).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

OFFICIAL_COMMIT = "0dd8855f858db114b8d33aaedcf0e9d6e15ba4da"
STEP = 100000
B = 2
TEXT_DIM = 768
CAPTION_TOKENS = 5
CFG_SCALE = 3.0

# Released config fields shared by the four families (the values of the released files).
_RELEASED_MODEL = dict(
    attention="graph", text_cond="adaln", latent_dim=512, ff_size=2048, num_layers=10,
    num_heads=8, dropout=0.0, use_spectral_rope=True, max_freqs=8, use_signnet=True,
    cond_mode="text", cond_mask_prob=0.1, use_joint_name_emb=True, use_graph_emb=False,
    use_depth_emb=True, concat_parent_features=True, num_tpos_queries=4,
    inject_tpos_to_adaln=True, use_graph_attn_bias=True, share_graph_attn_bias=False,
    gradient_checkpointing=False, text_encoder_type="t5",
    text_encoder_version="google/flan-t5-base",
)

# family -> (released name, released overrides, fixture shrink, joint counts of the two rigs)
FAMILIES = {
    "mixamo_f60": dict(
        released="unimate_mixamo_f60",
        released_model=dict(num_layers=6),
        dataset=dict(dataset_list=["mixamo"], max_joints=22, max_depth=7, balanced_stats=False,
                     use_aug=False, sampler_dataset_alpha=0.0),
        training=dict(batch_size=32, num_steps=120000, balanced=False), num_samples=3,
        shrink=dict(latent_dim=8, num_heads=2, ff_size=16, num_layers=2, max_joints=10),
        rigs=(9, 6), chain_rig=0),   # rig 0 is a chain deeper than max_depth: the clamp
    "uniml3d_f60_preview": dict(
        released="unimate_uniml3d_f60_preview", released_model={},
        dataset=dict(dataset_list=["truebones", "mixamo", "objaverse"], max_joints=61,
                     max_depth=19, balanced_stats=True, use_aug=True),
        training=dict(batch_size=16, num_steps=120000, balanced=True), num_samples=2,
        shrink=dict(latent_dim=8, num_heads=1, ff_size=16, num_layers=2, max_joints=8),
        rigs=(7, 4), chain_rig=None),
    "uniml3d_f60_v2": dict(
        released="unimate_uniml3d_f60_v2", released_model={},
        dataset=dict(dataset_list=["truebones", "mixamo", "objaverse"], max_joints=71,
                     max_depth=19, balanced_stats=True, use_aug=True, sampler_dataset_alpha=0.25),
        training=dict(batch_size=16, num_steps=100000, balanced=True), num_samples=2,
        # the released head width (64) at one head
        shrink=dict(latent_dim=64, num_heads=1, ff_size=32, num_layers=1, max_joints=8),
        rigs=(7, 5), chain_rig=None),
    "uniml3d_f60_v2_full_cross_attn": dict(
        released="unimate_uniml3d_f60_v2_full_cross_attn",
        released_model=dict(attention="full", text_cond="cross_attn"),
        dataset=dict(dataset_list=["truebones", "mixamo", "objaverse"], max_joints=71,
                     max_depth=19, balanced_stats=True, use_aug=True, sampler_dataset_alpha=0.25),
        training=dict(batch_size=16, num_steps=100000, balanced=True), num_samples=2,
        shrink=dict(latent_dim=16, num_heads=2, ff_size=32, num_layers=2, max_joints=6),
        rigs=(5, 3), chain_rig=None),
}


def released_config(family: str) -> dict:
    """The family's released config.json as a dict (key order as released)."""
    spec = FAMILIES[family]
    ds = spec["dataset"]
    name = {"mixamo_f60": "mixamo_60frames_graph_adaln",
            "uniml3d_f60_preview": "uniml3d_60frames_graph_adaln",
            "uniml3d_f60_v2": "uniml3d_60frames_graph_adaln_v2",
            "uniml3d_f60_v2_full_cross_attn": "uniml3d_60frames_full_cross_attn_v2"}[family]
    dataset = {
        "dataset_list": list(ds["dataset_list"]), "topology_condition_type": "tpos",
        "motion_repr": "unimate", "max_motion_length": 60, "max_joints": ds["max_joints"],
        "min_joints": 5, "max_depth": ds["max_depth"], "feature_len": 12,
        "use_dataset_stats": True, "balanced_stats": ds["balanced_stats"], "tie_std": False,
        "sampler_alpha": 0.5,
    }
    if "sampler_dataset_alpha" in ds:
        dataset["sampler_dataset_alpha"] = ds["sampler_dataset_alpha"]
    dataset.update({
        "test_split_ratio": 0.0, "split_seed": 42, "use_addition_aug": ds["use_aug"],
        "use_removal_aug": ds["use_aug"], "use_pooling_aug": ds["use_aug"],
        "use_perturbation_aug": ds["use_aug"], "ground_motion_height": True,
        "realign_feature": True,
    })
    model = dict(_RELEASED_MODEL)
    model.update(spec["released_model"])
    tr = spec["training"]
    return {
        "experiment": {"name": name, "output_dir": f"./outputs/{name}"},
        "truebones": {"type": "truebones", "path": "dataset/features/truebones", "objects_subset": "all"},
        "mixamo": {"type": "mixamo", "path": "dataset/features/mixamo"},
        "objaverse": {"type": "objaverse", "path": "dataset/features/objaverse",
                      "objects_num": -1, "filter_object": False},
        "dataset": dataset,
        "model": model,
        "scheduler": {"diffusion_steps": 100, "timestep_respacing": "", "rescale_timesteps": False,
                      "noise_schedule": "cosine", "scale_beta": 1.0, "predict_xstart": True,
                      "learn_sigma": False, "sigma_small": True},
        "training": {"batch_size": tr["batch_size"], "num_workers": 8, "seed": 10, "diff_model": "flow",
                     "learning_rate": 0.0001, "weight_decay": 1e-05, "adam_beta1": 0.9,
                     "adam_beta2": 0.99, "max_grad_norm": 1.0, "gradient_accumulation_steps": 1,
                     "warmup_ratio": 0.03, "min_lr_ratio": 0.05, "num_epochs": None,
                     "num_steps": tr["num_steps"], "log_interval": 50, "save_interval": 10000,
                     "lambda_geo": 0.5, "lambda_smooth": 0.1, "use_ema": True, "ema_decay": 0.9999,
                     "balanced": tr["balanced"]},
        "sampling": {"model_path": None, "output_dir": None, "seed": 10, "object_type": None,
                     "num_samples": spec["num_samples"], "num_repetitions": 3, "device": "cuda",
                     "cfg_scale": CFG_SCALE},
    }


def fixture_config(family: str) -> dict:
    """The released config with the fixture's widths, blocks, heads and joint slots."""
    cfg = released_config(family)
    shrink = dict(FAMILIES[family]["shrink"])
    cfg["dataset"]["max_joints"] = shrink.pop("max_joints")
    cfg["model"].update(shrink)
    return cfg


def import_official(src: Path):
    """Import the official modules the fixtures need from the copy at `src`."""
    if not (src / "unimate" / "models" / "denoiser" / "base.py").is_file():
        raise SystemExit(f"error: {src} does not hold the official unimate package")
    sys.path.insert(0, str(src))
    import unimate.models.denoiser as denoiser
    from unimate.inference.generate import ClassifierFreeSampleModel
    from unimate.models.flow import transport
    from unimate.models.text_encoder.factory import get_text_encoder_dim
    from unimate.training.ema import EMAModel
    from unimate.utils import topology_utils
    return dict(denoiser=denoiser, cfg_wrapper=ClassifierFreeSampleModel, transport=transport,
                text_dim=get_text_encoder_dim, ema=EMAModel, topo=topology_utils)


def build_model(off: dict, cfg: dict):
    """The official denoiser class and keyword arguments that models.factory.create_model passes."""
    m, d = cfg["model"], cfg["dataset"]
    classes = {("full", "adaln"): "UniMateFullAdaLN", ("full", "cross_attn"): "UniMateFullCrossAttn",
               ("graph", "adaln"): "UniMateGraphAdaLN", ("graph", "cross_attn"): "UniMateGraphCrossAttn"}
    cls_name = classes[(m["attention"], m["text_cond"])]
    kwargs = dict(
        feature_len=d["feature_len"], max_motion_length=d["max_motion_length"],
        max_joints=d["max_joints"], max_depth=d["max_depth"], latent_dim=m["latent_dim"],
        ff_size=m["ff_size"], num_layers=m["num_layers"], num_heads=m["num_heads"],
        dropout=m["dropout"], use_spectral_rope=m["use_spectral_rope"], max_freqs=m["max_freqs"],
        use_signnet=m["use_signnet"], cond_mode=m["cond_mode"], cond_mask_prob=m["cond_mask_prob"],
        text_dim=off["text_dim"](m["text_encoder_type"], m["text_encoder_version"]),
        use_joint_name_emb=m["use_joint_name_emb"], use_graph_emb=m["use_graph_emb"],
        use_depth_emb=m["use_depth_emb"], concat_parent_features=m["concat_parent_features"],
        num_tpos_queries=m["num_tpos_queries"], inject_tpos_to_adaln=m["inject_tpos_to_adaln"],
    )
    if cls_name == "UniMateGraphAdaLN":
        kwargs.update(use_graph_attn_bias=m["use_graph_attn_bias"],
                      share_graph_attn_bias=m["share_graph_attn_bias"],
                      gradient_checkpointing=m["gradient_checkpointing"])
    elif cls_name == "UniMateGraphCrossAttn":
        kwargs.update(share_graph_attn_bias=m["share_graph_attn_bias"],
                      gradient_checkpointing=m["gradient_checkpointing"])
    return getattr(off["denoiser"], cls_name)(**kwargs)


def randomize_(model, gen):
    """Overwrite every parameter with random values of a working scale.

    The official init zeroes the adaLN, output and cross-attention projections; random values
    there make every path of the network contribute, so a parity test can see each of them.
    Linear-like matrices get std 1/sqrt(fan_in), biases std 0.1, norm gains 1 + 0.2 N(0, 1),
    embeddings and learned tokens N(0, 1), the graph-bias scalars U(0.5, 1.5).
    """
    import torch

    norm_weights = {id(mod.weight) for mod in model.modules() if type(mod).__name__ == "LlamaRMSNorm"}
    embeddings = {id(mod.weight) for mod in model.modules() if isinstance(mod, torch.nn.Embedding)}
    with torch.no_grad():
        for name, p in model.named_parameters():
            if id(p) in norm_weights:
                p.copy_(1.0 + 0.2 * torch.randn(p.shape, generator=gen))
            elif id(p) in embeddings or name.endswith(("queries", "null_caption")):
                p.copy_(torch.randn(p.shape, generator=gen))
            elif name.endswith("_scale"):
                p.copy_(0.5 + torch.rand(p.shape, generator=gen))
            elif p.ndim >= 2:
                p.copy_(torch.randn(p.shape, generator=gen) / np.sqrt(p.shape[-1]))
            else:
                p.copy_(0.1 * torch.randn(p.shape, generator=gen))


def random_parents(n: int, rng: np.random.Generator, chain: bool) -> np.ndarray:
    """A valid rooted tree (parents[0] = -1, parents[j] < j); `chain` makes it one long chain."""
    parents = np.full(n, -1, dtype=np.int64)
    for j in range(1, n):
        parents[j] = j - 1 if chain else int(rng.integers(0, j))
    return parents


def make_batch(off: dict, cfg: dict, spec: dict, rng: np.random.Generator):
    """Inputs and the padded cond batch, laid out as the official collate lays them out."""
    J, T = cfg["dataset"]["max_joints"], cfg["dataset"]["max_motion_length"]
    F = cfg["dataset"]["feature_len"]
    K = cfg["model"]["max_freqs"]
    topo = off["topo"]
    n_joints = np.array(spec["rigs"], dtype=np.int64)
    parents = np.full((B, J), -1, dtype=np.int64)
    cond = {
        "motion_length": np.full(B, T, dtype=np.int64),   # inference pins it to the full window
        "n_joints": n_joints,
        "tpos_first_frame": np.zeros((B, J, F), np.float32),
        "tpos_first_frame_parents": np.zeros((B, J, F), np.float32),
        "joint_depths": np.zeros((B, J), np.int64),
        "joint_relations": np.zeros((B, J, J), np.int64),
        "graph_dist": np.zeros((B, J, J), np.int64),
        "spectral_feats": np.zeros((B, J, K), np.float32),
        "joint_names_emb": np.zeros((B, J, TEXT_DIM), np.float32),
        "caption_emb": np.zeros((B, TEXT_DIM), np.float32),
        "caption_tokens": np.zeros((B, CAPTION_TOKENS, TEXT_DIM), np.float32),
        "caption_mask": np.zeros((B, CAPTION_TOKENS), bool),
    }
    for b, n in enumerate(n_joints):
        par = random_parents(int(n), rng, chain=spec["chain_rig"] == b)
        parents[b, :n] = par
        tpos = rng.normal(size=(n, F)).astype(np.float32)
        cond["tpos_first_frame"][b, :n] = tpos
        # the official build_parent_features: the root keeps its own row
        cond["tpos_first_frame_parents"][b, :n] = np.where((par >= 0)[:, None], tpos[np.maximum(par, 0)], tpos)
        cond["joint_depths"][b, :n] = topo.compute_joint_depths(par)
        rel, dist = topo.compute_edge_relations_and_distances(par, max_path_len=5)
        cond["joint_relations"][b, :n, :n] = rel
        cond["graph_dist"][b, :n, :n] = dist
        eig, _ = topo.compute_laplacian_eigenvectors(par, max_freqs=K)
        cond["spectral_feats"][b, :n] = eig
        cond["joint_names_emb"][b, :n] = 0.2 * rng.normal(size=(n, TEXT_DIM))
    # sample 0 has a caption; sample 1 has none (zero vector, zero tokens, token 0 valid)
    tokens = 0.2 * rng.normal(size=(CAPTION_TOKENS, TEXT_DIM)).astype(np.float32)
    cond["caption_tokens"][0] = tokens
    cond["caption_emb"][0] = tokens.mean(axis=0)
    cond["caption_mask"][0] = True
    cond["caption_mask"][1, 0] = True
    inputs = dict(
        x=rng.normal(size=(B, J, F, T)).astype(np.float32),
        timesteps=np.array([0.25, 0.8], np.float32),
        noise=rng.normal(size=(B, J, F, T)).astype(np.float32),
        parents=parents,
    )
    return inputs, cond


def random_stats(cfg: dict, rng: np.random.Generator) -> dict:
    """Random stats in the official layout: per dataset type, root and local mean/std (12,)."""
    F = cfg["dataset"]["feature_len"]
    return {ds: {"mean_root": rng.normal(scale=0.3, size=F).astype(np.float32),
                 "std_root": rng.uniform(0.2, 1.5, size=F).astype(np.float32),
                 "mean_local": rng.normal(scale=0.3, size=F).astype(np.float32),
                 "std_local": rng.uniform(0.2, 1.5, size=F).astype(np.float32)}
            for ds in cfg["dataset"]["dataset_list"]}


def stats_per_joint(stats: dict, ds: str, n: int, J: int):
    """(J, 12) mean and std as the official conditioning builds them (std 1 on padding)."""
    F = len(stats[ds]["mean_root"])
    mean, std = np.zeros((J, F), np.float32), np.ones((J, F), np.float32)
    mean[0], std[0] = stats[ds]["mean_root"], stats[ds]["std_root"]
    mean[1:n], std[1:n] = stats[ds]["mean_local"], stats[ds]["std_local"]
    return mean, std


class _Counter:
    """Records the flow time of every denoiser call (a forward pre-hook)."""

    def __init__(self, model):
        self.ts = []
        self.handle = model.register_forward_pre_hook(self._hook)

    def _hook(self, module, args):
        self.ts.append(float(args[1][0]))

    def take(self):
        ts, self.ts = self.ts, []
        return ts


def run_family(off: dict, family: str, out_dir: Path, seed: int) -> dict:
    """Build, randomise, save and run one family; returns the npz arrays."""
    import torch

    spec = FAMILIES[family]
    cfg = fixture_config(family)
    rng = np.random.default_rng([seed, list(FAMILIES).index(family)])
    gen = torch.Generator().manual_seed(seed * 1000 + list(FAMILIES).index(family))

    torch.manual_seed(seed)
    model = build_model(off, cfg)
    randomize_(model, gen)
    ema = off["ema"](parameters=model.parameters(), decay=cfg["training"]["ema_decay"], use_ema_warmup=True)
    with torch.no_grad():
        for s in ema.shadow_params:
            s.add_(0.02 * (s.abs().mean() + 1e-3) * torch.randn(s.shape, generator=gen))
    ema.optimization_step = STEP
    exp = out_dir / family
    (exp / "checkpoints").mkdir(parents=True)
    (exp / "config.json").write_text(json.dumps(cfg, indent=2) + "\n")
    stats = random_stats(cfg, rng)
    np.save(exp / "dataset_stats.npy", stats, allow_pickle=True)
    ckpt = exp / "checkpoints" / f"checkpoint_step_{STEP}.pt"
    torch.save({"model_state_dict": model.state_dict(), "ema_state_dict": ema.state_dict()}, ckpt)

    inputs, cond_np = make_batch(off, cfg, spec, rng)
    J = cfg["dataset"]["max_joints"]
    ds = cfg["dataset"]["dataset_list"][0]
    means, stds = zip(*(stats_per_joint(stats, ds, int(n), J) for n in cond_np["n_joints"]))
    cond_np["mean"], cond_np["std"] = np.stack(means), np.stack(stds)

    # Load the checkpoint back the way the official sample.py does: raw weights, then the EMA
    # shadow copied into parameters() (the file must load under weights_only=True).
    def load(use_ema: bool):
        m = build_model(off, cfg)
        sd = torch.load(ckpt, map_location="cpu", weights_only=True)
        m.load_state_dict(sd["model_state_dict"])
        if use_ema:
            e = off["ema"](parameters=m.parameters(), decay=cfg["training"]["ema_decay"], use_ema_warmup=True)
            e.load_state_dict(sd["ema_state_dict"])
            e.copy_to(m.parameters())
        return m.eval()

    cond = {k: torch.from_numpy(v) for k, v in cond_np.items()}
    x = torch.from_numpy(inputs["x"])
    t = torch.from_numpy(inputs["timesteps"])
    noise = torch.from_numpy(inputs["noise"])
    tr = off["transport"]
    transport = tr.Transport(model_type=tr.ModelType.VELOCITY, path_type=tr.PathType.LINEAR,
                             loss_type=tr.WeightType.NONE, train_eps=0, sample_eps=0,
                             lambda_geo=0.5, lambda_smooth=0.1)
    sampler = tr.Sampler(transport)

    class Unconditional(torch.nn.Module):
        """sample.py's cfg == 1 wrapper: the caption is always dropped."""

        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, x, timesteps, cond=None):
            return self.inner(x, timesteps, cond, force_mask=True)

    res = {}
    with torch.no_grad():
        res["forward_raw"] = load(False)(x, t, cond)
        model = load(True)
        res["forward"] = model(x, t, cond)
        res["forward_force_mask"] = model(x, t, cond, force_mask=True)
        counter = _Counter(model)
        guided = off["cfg_wrapper"](model, cfg_scale=CFG_SCALE)
        res["euler"] = sampler.sample_ode(sampling_method="euler", num_steps=50)(noise, guided, cond=cond)[-1]
        res["euler_nfe"] = len(counter.take()) // 2
        res["euler_cfg1"] = sampler.sample_ode(sampling_method="euler", num_steps=50)(
            noise, Unconditional(model), cond=cond)[-1]
        counter.take()
        res["dopri5"] = sampler.sample_ode()(noise, guided, cond=cond)[-1]
        ts = counter.take()
        res["dopri5_nfe"], res["dopri5_ts"] = len(ts) // 2, np.array(ts[::2], np.float32)
        res["dopri5_tight"] = sampler.sample_ode(atol=1e-8, rtol=1e-6)(noise, guided, cond=cond)[-1]
        ts = counter.take()
        res["dopri5_tight_nfe"], res["dopri5_tight_ts"] = len(ts) // 2, np.array(ts[::2], np.float32)
    arrays = dict(inputs)
    arrays.update({f"cond.{k}": v for k, v in cond_np.items()})
    for k, v in res.items():
        arrays[k] = v.numpy().astype(np.float32) if isinstance(v, torch.Tensor) else np.asarray(v)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"{family}: {type(model).__name__} {n_params} parameters, euler nfe {res['euler_nfe']}, "
          f"dopri5 nfe {res['dopri5_nfe']} (t up to {max(res['dopri5_ts']):.3f}), "
          f"tight nfe {res['dopri5_tight_nfe']}, "
          f"|dopri5 - tight| max {np.abs(arrays['dopri5'] - arrays['dopri5_tight']).max():.2e} "
          f"(largest |dopri5_tight| {np.abs(arrays['dopri5_tight']).max():.2f})")
    return arrays


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--official-src", type=Path, required=True,
                        help="root of a copy of the official UniMate tree (outside this repository)")
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--families", nargs="*", default=list(FAMILIES), choices=list(FAMILIES))
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    off = import_official(args.official_src.resolve())
    args.out.mkdir(parents=True, exist_ok=True)
    # Build everything in a temporary folder next to the output, then move it in place.
    with tempfile.TemporaryDirectory(dir=args.out, prefix=".tmp-") as tmp:
        tmp = Path(tmp)
        for family in args.families:
            arrays = run_family(off, family, tmp, args.seed)
            np.savez_compressed(tmp / f"{family}.npz", **arrays)
        for family in args.families:
            if (args.out / family).exists():
                shutil.rmtree(args.out / family)
            os.replace(tmp / family, args.out / family)
            os.replace(tmp / f"{family}.npz", args.out / f"{family}.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
