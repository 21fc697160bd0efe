"""Evaluation: metrics of generated clips (numpy only; no JAX at import)."""
from unimate_jax.eval.control import ControlFigures, control_figures

__all__ = ["ControlFigures", "control_figures"]
