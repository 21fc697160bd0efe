"""Post-processes on decoded clips (numpy; no JAX at import)."""
from unimate_jax.post.ground import clamp_to_ground

__all__ = ["clamp_to_ground"]
