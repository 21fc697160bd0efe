"""The evaluation protocol behind `unimate evaluate`: splits, generation, scoring and tables.

`eval.splits` (rigs and prompts), `eval.generate` (clips through `inference.batch`),
`eval.score` (the metrics of `unimate_jax.metrics`), `eval.report` (tables) and
`eval.protocol.evaluate` (all four). Split configs ship in `eval.configs`;
`unimate train-judge` trains the bundled text-consistency judge.
"""
from unimate_jax.eval.splits import ProtocolError

__all__ = ["ProtocolError"]
