"""The `rover-stability` command line: a registry of subcommands (`cli.commands`).
"""
