"""`python -m unimate_jax.cli ARGS` is `unimate ARGS`."""
import sys

from unimate_jax.cli import main

sys.exit(main())
