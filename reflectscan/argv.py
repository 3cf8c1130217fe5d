"""The argument parser of every command: one-line errors, exit 2, and an option given once.

argparse keeps the last value of an option given twice: ``select --th1 10 --th1 30`` selected with 30 degrees
and ``scan --lights 0 --lights 5`` captured light 5 alone, exit 0 (a script that appends its own ``--lights``
to a user's never said which won).  :class:`Parser` refuses a single-valued option given again, naming it;
an option meant to repeat (``action="append"``, ``report --reference``) repeats as before.

argparse also takes a value that starts with ``-`` for an option unless it is a plain negative number:
``render --light -100,0,200`` (a light on the -X side) and ``--view -1e1`` were "expected one argument".  Such a
value, a dash then a digit or a point, is the option's value here (:func:`_joined`); a positional that starts with
``-`` (a folder named ``-s``) is named in the refusal, with the ways to give it.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence
from typing import Any, NoReturn

#: a value that starts like a negative number (``-100,0,200``, ``-1e1``, ``-.5``), never like an option name
NEGATIVE = re.compile(r"-[0-9.]")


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
        #: the arguments of this parse that start with ``-`` and name no option of this parser
        self.dashed: list[str] = []
        #: options of this parse followed by such an argument, and that argument
        self.valued: dict[str, str] = {}

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        self.given = {}          # dest -> the option string that gave it, in this parse
        self.dashed, self.valued = [], {}
        try:
            return super().parse_known_args(None if args is None else self._joined(list(args)), namespace)
        finally:
            self.given = None

    def _joined(self, args: list[str]) -> list[str]:
        """``args`` with each single-valued option followed by a :data:`NEGATIVE` value given as ``--opt=value``
        (after ``--`` nothing changes); the other arguments that start with ``-`` are kept in ``dashed``."""
        out: list[str] = []
        i = 0
        while i < len(args):
            a = args[i]
            if a == "--":
                return out + args[i:]
            action = self._option(a)
            if action is not None and action.nargs is None and i + 1 < len(args) and NEGATIVE.match(args[i + 1]):
                out.append(f"{a}={args[i + 1]}")
                i += 2
                continue
            if action is None and a.startswith("-") and a != "-":
                self.dashed.append(a)
            elif action is not None and action.nargs is None and i + 1 < len(args) and args[i + 1][:1] == "-" \
                    and self._option(args[i + 1]) is None:
                self.valued[a] = args[i + 1]         # --out -r.png: argparse says "expected one argument"
            out.append(a)
            i += 1
        return out

    def _option(self, arg: str) -> argparse.Action | None:
        """The option ``arg`` names (exactly, or a unique abbreviation of a long option), else None."""
        if arg in self._option_string_actions:
            return self._option_string_actions[arg]
        if not arg.startswith("--") or "=" in arg:
            return None
        hits = {a for name, a in self._option_string_actions.items() if name.startswith(arg)}
        return hits.pop() if len(hits) == 1 else None

    def error(self, message: str) -> NoReturn:
        dashed: Sequence[str] = getattr(self, "dashed", None) or []
        if dashed and message.startswith("the following arguments are required") and not message.count("--"):
            message += (f" ({dashed[0]!r} was read as an option: give a name that starts with '-' as "
                        f"./{dashed[0]}, or after --)")
        valued = next(((o, v) for o, v in (getattr(self, "valued", None) or {}).items()
                       if message.startswith(f"argument {o}") and message.endswith("expected one argument")), None)
        if valued:
            message += f" (a value that starts with '-' is given as {valued[0]}={valued[1]})"
        self.exit(2, f"{self.prog}: error: {message}\n")
