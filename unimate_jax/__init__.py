"""unimate-jax: UniMate (text-conditioned flow matching for any skeleton) in JAX/Flax.

Importing the package is cheap: JAX loads only with the modules that need it.
"""
__version__ = "0.1.0"
