"""A tiny TADiT for tests and CPU notebooks: compiles in seconds.

Same variants as configs/paper.py.
"""
from unimate_jax.model import config as config_lib
from unimate_jax.train import config as train_lib


def model_overrides() -> dict:
    # text_dim / name_dim 384: data.text_encoder="minilm", the packaged all-MiniLM-L6-v2.
    return dict(num_blocks=2, d_model=32, num_heads=2, ffn_dim=128, d_e=8, m=8, signnet_hidden=8,
                n_q=2, text_dim=384, name_dim=384, max_hops=8, max_depth=8,
                joint_buckets=(8, 16, 32, 64, 128), num_frames=8)


def get_config(arg: str = ""):
    config = config_lib.base_config(**model_overrides())
    config.sampling.num_steps = 8
    # train/data/mesh: a CPU-sized run (zoo data generated and cached when data.dir is empty).
    train_lib.add_sections(
        config,
        train=dict(steps=200, batch_size=8, learning_rate=3e-3, log_every=1, checkpoint_every=10),
        data=dict(text_encoder="minilm", num_frames=8, zoo_clips_per_family=2, zoo_frames=40),
        mesh=dict(shape=(-1, 1, 1)))
    return config_lib.apply_variants(config, arg, train_lib.TRAIN_VARIANTS)
