"""The argument parser of every command: one-line errors, exit 2, and an option given once.

argparse keeps the last value of an option given twice: ``select --th1 10 --th1 30`` selected with 30 degrees
and ``scan --lights 0 --lights 5`` captured light 5 alone, exit 0 (a script that appends its own ``--lights``
to a user's never said which won).  :class:`Parser` refuses a single-valued option given again, naming it;
an option meant to repeat (``action="append"``, ``report --reference``) repeats as before.
"""

from __future__ import annotations

import argparse
from typing import Any, NoReturn


def _once(base: type[argparse.Action]) -> type[argparse.Action]:
    """``base`` (an argparse action that keeps one value) refusing its option a second time on one line."""

    class Once(base):  # type: ignore[valid-type, misc]
        def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                     option_string: str | None = None) -> None:
            given = getattr(parser, "given", None)
            if option_string is not None and given is not None:
                if self.dest in given:
                    earlier = given[self.dest]
                    said = "" if earlier == option_string else f" (as {earlier}, then {option_string})"
                    raise argparse.ArgumentError(self, f"given more than once{said}: give it once")
                given[self.dest] = option_string
            super().__call__(parser, namespace, values, option_string)

    Once.__name__ = f"Once{base.__name__}"
    return Once


#: the registered actions that keep one value, by their name in ``add_argument(action=...)`` (None: no action given)
SINGLE_VALUED: tuple[str | None, ...] = (None, "store", "store_const", "store_true", "store_false")


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line and exit 2, and whose single-valued options
    (:data:`SINGLE_VALUED`; positionals, ``append`` and ``count`` aside) may be given once per command."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for name in SINGLE_VALUED:
            self.register("action", name, _once(self._registry_get("action", name)))
        self.given: dict[str, str] | None = None

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self.given = {}          # dest -> the option string that gave it, in this parse
        try:
            return super().parse_known_args(args, namespace)
        finally:
            self.given = None

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")
