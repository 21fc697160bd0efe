"""What the bundled default model never trains on, so that the evaluation can hold it out.

`configs/default.py` trains on every other zoo family and naming style; the `zoo_heldout`
evaluation split (`unimate_jax.eval.configs.zoo_heldout`) draws its rigs from these. Both read
them here, so an installed package evaluates without the repository's configs/ folder.
"""
HELD_OUT_FAMILIES = ("spider",)
HELD_OUT_STYLES = ("blender",)
