"""The training state: one pytree holding everything a step reads and writes."""
from __future__ import annotations

from typing import Any, Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct


@struct.dataclass
class TrainState:
    """Pure training state (no callables inside, so it jits, shards and checkpoints as a pytree).

    Attributes:
      step: () int32, number of optimisation steps applied so far.
      params: f32 parameter tree (compute may be bf16; master weights stay f32).
      ema_params: EMA of `params`, same tree and sharding.
      opt_state: optax state of `make_optimizer`.
      rng: base PRNG key; step n uses `fold_in(rng, n)`, so the stream is a function of the step.
    """

    step: jax.Array
    params: Any
    ema_params: Any
    opt_state: Any
    rng: jax.Array


def init_state(init_params: Callable[[jax.Array], Any], tx: optax.GradientTransformation,
               rng: jax.Array, *, boxed: bool = False) -> TrainState:
    """Builds the initial state from `init_params(key) -> params` (Linen variables' "params").

    With `boxed=True` the params keep their `nn.LogicallyPartitioned` boxes (and so does the
    optimizer state built from them); that form is only for `jax.eval_shape` +
    `nn.get_partition_spec`, which read the logical axis names off the boxes.
    """
    init_key, base_key = jax.random.split(rng)
    params = init_params(init_key)
    if not boxed:
        params = nn.unbox(params)
    # EMA starts at the initial weights (copy, so donation never aliases the two trees).
    ema = jax.tree.map(jnp.copy, params)
    return TrainState(step=jnp.zeros((), jnp.int32), params=params, ema_params=ema,
                      opt_state=tx.init(params), rng=base_key)
