"""The evaluation splits shipped with the package, one module per split (`get_config(arg)`):
`unimate evaluate --config zoo_heldout|truebones[:variant]` loads them by name."""
