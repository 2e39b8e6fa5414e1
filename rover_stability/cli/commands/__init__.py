"""Subcommands of ``rover-stability``: one module per subcommand (the CLI hook).

Each module registers itself with :func:`rover_stability.cli.main.register`; every module here
whose name does not start with ``_`` is imported by :func:`rover_stability.cli.main.load_subcommands`.
See :mod:`rover_stability.cli.main` for an example.
"""
