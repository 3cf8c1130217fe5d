"""``python -m app`` and ``reflectscan gui``: the window's options, and ``main()`` that opens it.

Every bad option or device is one line (``reflectscan gui: error: ...``), exit 2, before any window opens;
the window itself is :func:`app.main.build`.
"""

from __future__ import annotations

import argparse
import logging
import sys

from PySide6.QtWidgets import QApplication

from app.notify import ExceptHook


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from reflectscan.argv import Parser  # one-line errors, exit 2, and every option given once, as the CLI's
    p = Parser(prog="python -m app", description="the ReflectScan window")
    p.add_argument("--scanner", default="sim:duck", help="sim[:OBJECT] or serial:PORT (default sim:duck)")
    p.add_argument("--mover", default="sim", help="sim or serial:PORT (default sim)")
    p.add_argument("--session", default=None, metavar="DIR", help="open this session folder")
    p.add_argument("--size", default="128x64", metavar="WxH", help="simulated scanner image size")
    p.add_argument("--light", default=None, metavar="X,Y,Z",
                   help="the virtual light, mm from the object centre (default the paper's 0,0,200)")
    p.add_argument("--screenshot", default=None, metavar="FILE.png",
                   help="with --session: wait until the views have drawn, save the whole window, exit")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Open the window on the given devices (default: the simulated rig looking at the duck)."""
    from app.devices import startup_devices
    from app.main import build
    from core.errors import ReflectScanError

    args, devices = parse_args(argv), None
    from app.screenshot import check_screenshot_args, light_problem
    # checked before any window opens (a bad --light raised out of main() with a traceback)
    problem = check_screenshot_args(args) if args.screenshot else light_problem(args.light)
    try:
        devices = None if problem else startup_devices(args.scanner, args.mover, args.size)
    except ReflectScanError as e:       # a bad --scanner, --mover or --size, a port that does not open
        problem = str(e)
    if problem or devices is None:
        print(f"reflectscan gui: error: {problem}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    settings = None
    if args.screenshot:                 # a fresh layout, not the operator's saved one
        from app.screenshot import fresh_settings
        settings = fresh_settings()
    scanner, mover, sspec, mspec = devices
    win = build(scanner, mover, object_name=sspec.arg or "duck", settings=settings)
    win.devices.show_specs(sspec, mspec)  # Reconnect reopens these (the pickers said sim:duck whatever was opened)
    hook = ExceptHook(win.notifier).install()
    if args.light:
        from core.relight import parse_light
        win.relight.set_start_light(parse_light(args.light))
    if args.screenshot:
        from app.screenshot import ScreenshotWhenReady
        shooter = ScreenshotWhenReady(win, args.screenshot)  # noqa: F841 (kept alive until exit)
    win.show()                          # before any drawing: the 3-D view initialises its GL context on show
    if args.session:
        win.open_session(args.session)
    try:
        return app.exec()
    finally:
        hook.uninstall()
        win.rig.close_devices()
