import sys

from gearpd_jax.cli.app import main

sys.exit(main())
