"""The ``reflectscan`` command: one entry point, one module per subcommand.

Each module in ``reflectscan.commands`` defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``.  Exit codes: 0 success,
2 bad input (one-line reason on stderr), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import NoReturn

from core.errors import Cancelled, ReflectScanError
from reflectscan import __version__, commands


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="reflectscan", description="Scan objects, select lights, estimate reflectance.")
    parser.add_argument("--version", action="version", version=f"reflectscan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    mods = [importlib.import_module(f"reflectscan.commands.{m.name}")
            for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")]
    for mod in sorted(mods, key=lambda m: getattr(m, "ORDER", 50)):
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _parser=p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # name the subcommand in the message: "reflectscan info: error: ..."
        getattr(args, "_parser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except Cancelled as e:
        print(f"reflectscan {args.command}: cancelled: {e}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"reflectscan {args.command}: interrupted; completed files are kept", file=sys.stderr)
        return 130
    except ReflectScanError as e:
        print(f"reflectscan {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"reflectscan {args.command}: error: {e.filename or ''} {e.strerror or e}".replace("  ", " "),
              file=sys.stderr)
        return 2
