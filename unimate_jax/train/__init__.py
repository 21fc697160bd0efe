"""Training: config sections (`config`), optimizer + EMA (`optimizer`), `TrainState` (`state`),
the jitted step (`step`), mesh + logical rules (`sharding`), Orbax checkpoints (`checkpoint`),
metrics.jsonl (`metrics`), the UniMate task binding (`task`) and the loop (`loop`:
`train_and_evaluate(config, workdir)`, `main(argv)` for `unimate train`).

Importing this package imports nothing heavy; `config` is JAX-free (configs import it).
"""
