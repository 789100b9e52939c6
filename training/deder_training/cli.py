"""The ``deder`` command line: discovers one subcommand per module in ``deder_training.commands``."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from deder_training import __version__, commands


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="deder",
        description="DeDer on ROS 2: expert data, rationale distillation, evaluation, bags and bring-up.",
    )
    parser.add_argument("--version", action="version", version=f"deder {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    debug = dict(action="store_true", default=argparse.SUPPRESS,
                 help="show the Python traceback of an error instead of one line (as DEDER_DEBUG=1)")
    parser.add_argument("--debug", **debug)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    for command in sub.choices.values():  # `deder eval --debug ...` works as well as `deder --debug eval`
        command.add_argument("--debug", **debug)
    return parser


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that report a user mistake (a bad value, a missing or corrupt file or checkpoint):
    they end a command with one ``deder <cmd>: error: ...`` line instead of a traceback."""
    from deder_pretrained.checkpoint import CheckpointError

    from deder_training.rationales.construction import TeacherUnavailable

    return ValueError, OSError, CheckpointError, TeacherUnavailable


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``deder`` console script; returns the process exit code.

    A user mistake ends in one error line and exit 1; ``--debug`` or ``DEDER_DEBUG=1`` shows the
    traceback instead.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except user_errors() as err:
        if getattr(args, "debug", False) or os.environ.get("DEDER_DEBUG") == "1":
            raise
        print(f"deder {args.command}: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
