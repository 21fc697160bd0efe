"""Evaluation: metrics of generated clips (numpy only; no JAX at import).

The text-consistency judge is `unimate_jax.eval.text_consistency` (not re-exported here, so that
`python -m unimate_jax.eval.text_consistency` runs it cleanly); the protocol behind
`unimate evaluate` is `unimate_jax.eval.protocol`.
"""
from unimate_jax.eval.control import ControlFigures, control_figures
from unimate_jax.eval.diversity import DiversityError, diversity
from unimate_jax.eval.fid import (FidError, FidReport, fid, frechet_distance, frechet_distance_from_stats,
                                  normalize_features, per_skeleton_fid)
from unimate_jax.eval.foot_contact import (FootContactError, FootContactMetrics, animation_foot_contact,
                                           contact_joints, foot_contact_metrics, ground_height,
                                           mean_foot_contact, rest_root_height, skating_ratio,
                                           sliding_distance)
from unimate_jax.eval.kinetic import KineticError, kinetic_features
from unimate_jax.eval.protocol import ProtocolError

__all__ = [
    "ControlFigures", "control_figures",
    "DiversityError", "diversity",
    "FidError", "FidReport", "fid", "frechet_distance", "frechet_distance_from_stats", "normalize_features",
    "per_skeleton_fid",
    "FootContactError", "FootContactMetrics", "animation_foot_contact", "contact_joints",
    "foot_contact_metrics", "ground_height", "mean_foot_contact", "rest_root_height", "skating_ratio",
    "sliding_distance",
    "KineticError", "kinetic_features",
    "ProtocolError",
]
