"""The ``gearpd`` command: :mod:`.app` (the parser, ``simulate``), one module per other
subcommand (:mod:`.cases`, :mod:`.design`, :mod:`.gear`) and the shared :mod:`.options`."""

from gearpd_jax.cli.app import main

__all__ = ["main"]
