"""The ``reflectscan`` command: one entry point, one module per subcommand.

Each module in ``reflectscan.commands`` defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``.  Exit codes: 0 success,
2 bad input (one-line reason on stderr) or output lost (a broken pipe, a full disk: the work is done,
:mod:`reflectscan.streams`), 130 interrupted, 143 / 129 ended by SIGTERM / SIGHUP.

Ctrl-C at any moment, even during the heavy imports, ends with one line and exit 130 (a quiet
handler while C extensions initialise, then ``KeyboardInterrupt``, caught by :func:`main`).
SIGTERM and SIGHUP, while they have their default action, raise :class:`Terminated` (a
``KeyboardInterrupt``: the same clean-ups run), then one line and exit 128 + N; the window
keeps their default action.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

#: signals that end a run as Ctrl-C does (``kill``, a closed terminal), when nothing else handles them
STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def _interrupted_while_starting(signum, frame) -> None:  # pragma: no cover - timing dependent
    with contextlib.suppress(OSError):             # a closed or broken stderr
        os.write(2, b"reflectscan: interrupted\n" if signum == signal.SIGINT
                 else f"reflectscan: terminated by {signal.Signals(signum).name}\n".encode())
    os._exit(130 if signum == signal.SIGINT else 128 + signum)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread like Ctrl-C so that every clean-up runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminate(signum, frame) -> None:
    raise Terminated(signum)


def _taken(sig: signal.Signals) -> bool:
    """True when ``sig`` is still ours to take (an ignored SIGHUP, under ``nohup``, stays ignored)."""
    return signal.getsignal(sig) in (signal.SIG_DFL, _interrupted_while_starting)


if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    with contextlib.suppress(ValueError):  # not the main thread (imported by a worker): leave signals alone
        signal.signal(signal.SIGINT, _interrupted_while_starting)
        for _sig in STOP_SIGNALS:
            if _taken(_sig):
                signal.signal(_sig, _interrupted_while_starting)

import _thread  # noqa: E402
import argparse  # noqa: E402
import functools  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import pkgutil  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402

from core.errors import Cancelled, ReflectScanError  # noqa: E402
from reflectscan import __version__, commands, streams  # noqa: E402
from reflectscan.argv import Parser  # noqa: E402


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with ``only`` a command's name, just that command (its module alone is imported:
    ``emulate`` and ``ports`` start in a tenth of a second, the others skip the rest's numerics)."""
    parser = Parser(prog="reflectscan", description="Scan objects, select lights, estimate reflectance.")
    parser.add_argument("--version", action="version", version=f"reflectscan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    names = [m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")]
    mods = [importlib.import_module(f"reflectscan.commands.{n}") for n in ([only] if only in names else names)]
    for mod in sorted(mods, key=lambda m: getattr(m, "ORDER", 50)):
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run, _parser=p)
    return parser


#: arguments that name a file or folder: an empty one is refused (``--out ""`` scanned into the current folder)
PATH_ARGUMENTS = {"session", "out", "rig", "reference", "screenshot", "results", "a", "b", "object"}
#: arguments that name a file to write, by command: a trailing slash (a folder's name) is refused (``render --out
#: x.png/`` wrote the file x.png, ``compare --out figs/`` wrote figs.exr and figs.png beside the folder meant)
FILE_OUTPUTS = {"render": "out", "export": "out", "compare": "out", "gui": "screenshot"}
#: arguments that take a comma-separated list: an empty item is refused (``--faults ,,,`` was no fault, exit 0)
LIST_ARGUMENTS = {"lights", "faults", "objects", "sweep_objects", "light"}


def _check_text(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse NUL characters in any text argument (no path or name can hold one), and an empty path:
    ``--out "$UNSET"`` wrote a session into the current folder and ``info ""`` checked it, exit 0."""
    names = {a.dest: (a.option_strings[-1] if a.option_strings else a.metavar or a.dest)
             for a in parser._actions}
    for dest, value in vars(args).items():
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, str) and "\x00" in v for v in values):
            parser.error(f"argument {names.get(dest, dest)}: contains a NUL character")
        if dest in LIST_ARGUMENTS and isinstance(value, str):
            _check_list(parser, value, names.get(dest, dest))
        paths = [v for v in values if isinstance(v, str)] if dest in PATH_ARGUMENTS else []
        if any(not v.strip() for v in paths):
            parser.error(f"argument {names.get(dest, dest)}: is empty: give a file or folder ('.' is the current one)")
        if FILE_OUTPUTS.get(getattr(args, "command", "")) == dest and isinstance(value, str) \
                and value.rstrip().endswith(("/", "\\")):
            stem = (value.rstrip().rstrip("/\\") or "x") + ("/NAME" if args.command == "compare" else "")
            parser.error(f"argument {names.get(dest, dest)}: {value!r} ends in a slash, the name of a folder; give "
                         f"the name of the file to write (e.g. {stem})")
        for v in paths:
            if not _utf8(v):    # OpenImageIO's binding raised a TypeError traceback on such a name
                parser.error(f"argument {names.get(dest, dest)}: {v!r} is not valid UTF-8 (bytes of another "
                             f"encoding); OpenImageIO, which reads and writes every image, takes only UTF-8 names")


def _check_list(parser: argparse.ArgumentParser, value: str, option: str) -> None:
    """A comma-separated option's value without empty items (:func:`core.textlist.split_items`), or exit 2."""
    from core.errors import InvalidInput
    from core.textlist import split_items
    try:
        split_items(value, option)
    except InvalidInput as e:
        parser.error(str(e))


def _utf8(text: str) -> bool:
    """True when the bytes of the name ``text`` are UTF-8 (whatever the locale's encoding decoded them to)."""
    try:
        os.fsencode(text).decode("utf-8")
    except (UnicodeDecodeError, UnicodeEncodeError):
        return False
    return True


def _command_named(argv: list[str]) -> str | None:
    """The command ``argv`` starts with, if it starts with one (``--help``, ``--version``: none)."""
    return argv[0] if argv and not argv[0].startswith("-") else None


def _parse(argv: list[str] | None) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    parser = build_parser(_command_named(sys.argv[1:] if argv is None else argv))
    args, extra = parser.parse_known_args(argv)
    sub = getattr(args, "_parser", parser)
    if extra:  # name the subcommand in the message: "reflectscan info: error: ..."
        sub.error(f"unrecognized arguments: {' '.join(extra)}")
    _check_text(sub, args)
    return parser, args


def _set_sigint(handler) -> None:
    with contextlib.suppress(ValueError):  # not the main thread
        signal.signal(signal.SIGINT, handler)


def _take_stop_signals() -> list[signal.Signals]:
    """Make SIGTERM and SIGHUP raise :class:`Terminated` where they are ours; returns those taken."""
    taken = []
    with contextlib.suppress(ValueError):  # not the main thread
        for sig in STOP_SIGNALS:
            if _taken(sig):
                signal.signal(sig, _terminate)
                taken.append(sig)
    return taken


def _release(taken: list[signal.Signals]) -> None:
    for sig in taken:
        signal.signal(sig, signal.SIG_DFL)


def _interrupt_behind(e: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C (or SIGTERM, SIGHUP) that native code turned into an error of its own, if any: a C
    extension's import interrupted raises ``ImportError: initialization failed`` from it."""
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


#: set once a stop is reported: a lost one's copy (:func:`_send_again`) is not sent after it
_STOPPED = threading.Event()


def _redeliver_lost_interrupt(unraisable, *, previous) -> None:
    """``sys.unraisablehook`` while a command runs: a Ctrl-C (SIGTERM, SIGHUP) that landed where Python
    cannot raise it (a weakref callback of the import machinery) is sent again, to the code that runs
    next, instead of "Exception ignored in ..." and a run that goes on; anything else goes to ``previous``."""
    exc = unraisable.exc_value
    if not isinstance(exc, KeyboardInterrupt):
        previous(unraisable)
        return
    signum = getattr(exc, "signum", signal.SIGINT)
    while True:      # a moment later, from another thread: here it would be lost again
        try:         # (not threading.Timer: its start() waits, and a second Ctrl-C there escaped this hook)
            _thread.start_new_thread(_send_again, (signum,))
            return
        except KeyboardInterrupt as again:     # another stop landed here: a copy of the newest is enough
            signum = getattr(again, "signum", signum)


def _send_again(signum: int) -> None:
    """Send the lost stop again 10 ms later, unless a stop was reported meanwhile or the command is over (SIGINT
    ignored, or put back to its default action as the interpreter shuts down): the late copy then killed the
    process with exit -2 after its one line (the interrupted-scan test, once in CI)."""
    time.sleep(0.01)
    if not _STOPPED.is_set() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        os.kill(os.getpid(), signum)


def _stopped(command: str, stop: KeyboardInterrupt) -> int:
    """The one line and exit code of a Ctrl-C, or of SIGTERM / SIGHUP (:class:`Terminated`)."""
    _quiet_sigint()
    _STOPPED.set()
    if isinstance(stop, Terminated):
        print(f"{command}: terminated by {signal.Signals(stop.signum).name}; completed files are kept", file=sys.stderr)
        return 128 + stop.signum
    print(f"{command}: interrupted; completed files are kept", file=sys.stderr)
    return 130


def _quiet_sigint() -> None:
    """A second Ctrl-C while we report the first must not print a traceback."""
    _set_sigint(signal.SIG_IGN)


def main(argv: list[str] | None = None) -> int:
    """Run one command: its exit code (0, 2 bad input or lost output, 130 interrupted, 128 + N a signal)."""
    command = "reflectscan"
    given = list(sys.argv[1:] if argv is None else argv)     # the names an error line escapes whole
    taken: list[signal.Signals] = []
    hook = sys.unraisablehook
    streams.open_standard_descriptors()
    replaced = streams.guard()                     # a broken pipe drops the output, never the work
    warnings = streams.EscapedLines()
    _STOPPED.clear()                               # an in-process caller's next run
    try:
        _set_sigint(_interrupted_while_starting)   # imports of C extensions must not be interrupted
        parser, args = _parse(argv)
        if not getattr(args, "_run", None):
            parser.print_help(sys.stderr)
            return 2
        command = f"reflectscan {args.command}"
        if args.command != "gui":                  # the window logs in its own format (logging.basicConfig)
            logging.getLogger().addHandler(warnings)   # a device's text never reaches the terminal raw
        _set_sigint(signal.default_int_handler)    # from now on Ctrl-C is a KeyboardInterrupt caught below
        sys.unraisablehook = functools.partial(_redeliver_lost_interrupt, previous=hook)
        taken = _take_stop_signals()               # kill and a closed terminal end as Ctrl-C does
        if args.command == "gui":                  # but the window's event loop may not run Python for a while:
            _release(taken)                        # SIGTERM keeps its default action there
        import numpy as np

        from reflectscan.options import WARNINGS, print_warnings
        WARNINGS.clear()
        with np.errstate(all="ignore"):   # NaN marks what is not measured: no floating-point chatter on stderr
            code = int(args._run(args) or 0)
        print_warnings()                  # after the run's own lines; a refusal (raised) stays one line
        return _output_kept(command, code)
    except Cancelled as e:
        print(f"{command}: cancelled: {e}", file=sys.stderr)
        return 130
    except KeyboardInterrupt as e:                 # Terminated too
        return _stopped(command, e)
    except ReflectScanError as e:
        print(f"{command}: error: {_one_line(_with_option(e), streams.named(given, e))}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"{command}: error: {_one_line(os_error_text(e), streams.named(given, e))}", file=sys.stderr)
        return 2
    except Exception as e:
        stop = _interrupt_behind(e)
        if stop is None:
            raise
        return _stopped(command, stop)
    finally:
        _release(taken)                            # in-process callers (tests) get the default action back
        sys.unraisablehook = hook
        logging.getLogger().removeHandler(warnings)
        streams.restore(replaced)


def _output_kept(command: str, code: int) -> int:
    """``code``, or 2 and one line when the output could not all be written (``| head -1``, a full disk)."""
    lost = streams.lost_output()
    if lost is None or code != 0:
        return code
    print(f"{command}: error: {lost}: the rest of the output was dropped (the command's work is done)",
          file=sys.stderr)
    return 2


def entry() -> int:
    """The console command and ``python -m reflectscan``: :func:`main`, then Ctrl-C ignored.

    While the interpreter shuts down (numpy, embree and their threads take a moment) Python
    puts back the default SIGINT action, and a late Ctrl-C killed the process without a word
    (exit -2) instead of ending with the code ``main`` returned.  An ignored signal is left so.
    """
    try:
        return main()
    finally:
        _quiet_sigint()


#: core parameter names whose option is not ``--`` + the name with dashes
OPTIONS = {"th1_deg": "--th1", "th2_deg": "--th2", "fit_below_deg": "--fit-below"}


def _with_option(e: ReflectScanError) -> str:
    """The message, prefixed with the options behind the parameters core named (``param``, comma-separated)."""
    param = getattr(e, "param", None)
    text = str(e)
    if not param:
        return text
    options = [OPTIONS.get(name, "--" + name.replace("_", "-")) for name in param.split(",")]
    missing = [o for o in options if o not in text]
    return f"{' and '.join(missing)}: {text}" if missing else text


def os_error_text(e: OSError) -> str:
    """``PATH: reason`` (``PATH -> OTHER: reason`` for a rename), or the reason alone when the error names no file:
    the format of every other error line (it read "/proc/x.obj No such file or directory")."""
    reason = e.strerror or str(e) or type(e).__name__
    if e.filename is None:
        return reason
    where = os.fsdecode(e.filename) if isinstance(e.filename, (str, bytes)) else str(e.filename)
    if e.filename2 is not None:
        where += f" -> {os.fsdecode(e.filename2) if isinstance(e.filename2, (str, bytes)) else e.filename2}"
    return f"{where}: {reason}"


_one_line = streams.one_line
