"""The paper's TADiT (appendix B.1): 8 blocks, d=512, 8 heads, SwiGLU 2048, d_e=128, m=8, n_q=4.

Variants (comma-separated after ':'): no_graph_bias, no_spec_rope, linear_rope, no_topo,
no_names, cross_attention, fused, bf16, minilm, frames=N, blocks=N, steps=N, cfg=S.
Training tokens: dp, fsdp, dp_fsdp=N, tp=N, mesh=DxFxT, distributed, batch=N, train_steps=N.
"""
from unimate_jax.model import config as config_lib
from unimate_jax.train import config as train_lib


def model_overrides() -> dict:
    return {}


def get_config(arg: str = ""):
    config = config_lib.base_config(**model_overrides())
    # train/data/mesh: the appendix recipe, global batch 256 = 8 GPUs x 32, 100k steps.
    train_lib.add_sections(config, mesh=dict(shape=(-1, 1, 1)))
    return config_lib.apply_variants(config, arg, train_lib.TRAIN_VARIANTS)
