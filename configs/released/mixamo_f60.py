"""Released UniMate family `unimate_mixamo_f60` (graph attention, AdaLN text; Mixamo only, 22 joint slots, depth cap 7, 6 blocks).

OFFICIAL mirrors the architecture-relevant sections of the released `config.json` (Hugging Face
`Linzhan/UniMate`, `unimate_mixamo_f60/config.json`); `unimate_jax.official.family.model_config` maps it to
our TADiT with the release's architecture options. Variants: the model tokens (bf16, fused, ...).
"""
from unimate_jax.official import family

OFFICIAL = {'experiment': {'name': 'mixamo_60frames_graph_adaln'},
 'dataset': {'dataset_list': ['mixamo'],
             'topology_condition_type': 'tpos',
             'motion_repr': 'unimate',
             'max_motion_length': 60,
             'max_joints': 22,
             'min_joints': 5,
             'max_depth': 7,
             'feature_len': 12,
             'use_dataset_stats': True,
             'balanced_stats': False,
             'tie_std': False,
             'sampler_alpha': 0.5,
             'sampler_dataset_alpha': 0.0,
             'test_split_ratio': 0.0,
             'split_seed': 42,
             'use_addition_aug': False,
             'use_removal_aug': False,
             'use_pooling_aug': False,
             'use_perturbation_aug': False,
             'ground_motion_height': True,
             'realign_feature': True},
 'model': {'attention': 'graph',
           'text_cond': 'adaln',
           'latent_dim': 512,
           'ff_size': 2048,
           'num_layers': 6,
           'num_heads': 8,
           'dropout': 0.0,
           'use_spectral_rope': True,
           'max_freqs': 8,
           'use_signnet': True,
           'cond_mode': 'text',
           'cond_mask_prob': 0.1,
           'use_joint_name_emb': True,
           'use_graph_emb': False,
           'use_depth_emb': True,
           'concat_parent_features': True,
           'num_tpos_queries': 4,
           'inject_tpos_to_adaln': True,
           'use_graph_attn_bias': True,
           'share_graph_attn_bias': False,
           'gradient_checkpointing': False,
           'text_encoder_type': 't5',
           'text_encoder_version': 'google/flan-t5-base'},
 'sampling': {'cfg_scale': 3.0}}


def get_config(arg: str = ""):
    return family.released_config(OFFICIAL, arg)
