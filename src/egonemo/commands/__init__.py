"""Subcommands of the ``egonemo`` CLI, one module each (see :mod:`egonemo.cli`)."""
