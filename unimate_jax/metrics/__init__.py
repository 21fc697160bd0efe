"""Metrics of generated clips, numpy only: kinetic features, FID, diversity, foot contact, control
figures and the text-consistency judge (`metrics.text_consistency`, imported by name: it reads the
zoo). Contact detection itself is `unimate_jax.contact`; the protocol that drives a model is
`unimate_jax.eval`.
"""
from unimate_jax.metrics.control import ControlFigures, control_figures
from unimate_jax.metrics.diversity import DiversityError, diversity
from unimate_jax.metrics.fid import (FidError, FidReport, fid, frechet_distance, frechet_distance_from_stats,
                                     normalize_features, per_skeleton_fid)
from unimate_jax.metrics.foot_contact import (FootContactError, FootContactMetrics, animation_foot_contact,
                                              contact_joints, foot_contact_metrics, ground_height,
                                              mean_foot_contact, rest_root_height, skating_ratio,
                                              sliding_distance)
from unimate_jax.metrics.kinetic import KineticError, kinetic_features

__all__ = [
    "ControlFigures", "control_figures",
    "DiversityError", "diversity",
    "FidError", "FidReport", "fid", "frechet_distance", "frechet_distance_from_stats", "normalize_features",
    "per_skeleton_fid",
    "FootContactError", "FootContactMetrics", "animation_foot_contact", "contact_joints",
    "foot_contact_metrics", "ground_height", "mean_foot_contact", "rest_root_height", "skating_ratio",
    "sliding_distance",
    "KineticError", "kinetic_features",
]
