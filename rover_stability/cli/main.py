"""Command line interface: the ``rover-stability`` console script.

Subcommands come from a small registry, so each work item adds its own without editing this
file:

* HOOK: put a module ``rover_stability/commands/<name>.py`` that registers the subcommand::

      import argparse
      from rover_stability.cli.main import register

      def _arguments(parser: argparse.ArgumentParser) -> None:
          parser.add_argument("--scenario", default="flat")

      @register("demo", help="run the demo", arguments=_arguments)
      def run(args: argparse.Namespace) -> int:
          ...
          return 0

  Every module of :mod:`rover_stability.cli.commands` is imported when the parser is built
  (``--version`` builds none), so keep module-level imports light (import numpy, rclpy or
  matplotlib inside ``run``).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from rover_stability import __version__

RunFunction = Callable[[argparse.Namespace], int]
ArgumentsFunction = Callable[[argparse.ArgumentParser], None]

PROG = "rover-stability"

#: Package whose modules register subcommands (the hook, see the module docstring).
COMMANDS_PACKAGE = "rover_stability.cli.commands"


@dataclass(frozen=True)
class Subcommand:
    """One registered subcommand."""

    name: str
    help: str
    run: RunFunction
    arguments: ArgumentsFunction | None = None
    description: str | None = None


_REGISTRY: dict[str, Subcommand] = {}


def register(
    name: str,
    *,
    help: str,  # noqa: A002 - mirrors argparse
    arguments: ArgumentsFunction | None = None,
    description: str | None = None,
) -> Callable[[RunFunction], RunFunction]:
    """Decorator registering ``run(args) -> exit code`` as subcommand ``name``.

    Registering a name twice with another function raises ValueError.
    """

    def decorate(run: RunFunction) -> RunFunction:
        existing = _REGISTRY.get(name)
        if existing is not None and existing.run is not run:
            raise ValueError(f"subcommand {name!r} is already registered by {existing.run!r}")
        _REGISTRY[name] = Subcommand(name, help, run, arguments, description)
        return run

    return decorate


def registered() -> dict[str, Subcommand]:
    """The registry after loading every hook module (name -> Subcommand)."""
    load_subcommands()
    return dict(_REGISTRY)


_loaded = False


def load_subcommands() -> None:
    """Import every module of :data:`COMMANDS_PACKAGE` (each registers its subcommand)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    package = importlib.import_module(COMMANDS_PACKAGE)
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            importlib.import_module(f"{COMMANDS_PACKAGE}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per registered subcommand."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Tip-over stability of a four-wheeled legged rover."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in sorted(registered()):
        sub = _REGISTRY[name]
        subparser = subparsers.add_parser(
            name, help=sub.help, description=sub.description or sub.help
        )
        if sub.arguments is not None:
            sub.arguments(subparser)
        subparser.set_defaults(_run=sub.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rover-stability``."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list in (["--version"], ["-V"]):
        print(f"{PROG} {__version__}")  # fast path: imports no subcommand module
        return 0
    parser = build_parser()
    args = parser.parse_args(args_list)
    run: RunFunction | None = getattr(args, "_run", None)
    if run is None:
        parser.print_help()
        return 2
    return int(run(args))


if __name__ == "__main__":
    # `python -m rover_stability.cli.main`: run the imported module's main, so that the subcommand
    # modules (which import rover_stability.cli.main) register into the same registry, not __main__'s.
    from rover_stability.cli.main import main as _main

    sys.exit(_main())
