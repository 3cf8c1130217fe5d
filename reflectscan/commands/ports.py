"""``reflectscan ports``: list serial ports, real ones and running emulators."""

from __future__ import annotations

import argparse

NAME = "ports"
HELP = "list serial ports (pyserial) and running device emulators"
ORDER = 81


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--emulators-only", action="store_true", help="list only running emulators")


def run(args: argparse.Namespace) -> int:
    from serial.tools import list_ports

    from hardware.pty_server import running_emulators

    rows: list[tuple[str, str]] = []
    if not args.emulators_only:
        for info in sorted(list_ports.comports(), key=lambda i: i.device):
            desc = info.description if info.description and info.description != "n/a" else ""
            hw = info.hwid if info.hwid and info.hwid != "n/a" else ""
            rows.append((info.device, " ".join(x for x in (desc, hw) if x) or "serial port"))
    for emu in running_emulators():
        faults = f", faults {emu['faults']}" if emu.get("faults") else ""
        rows.append((emu["port"], f"reflectscan {emu['kind']} emulator (pid {emu['pid']}{faults})"))
    if not rows:
        print("no serial ports found (start an emulator with: reflectscan emulate mover|scanner)")
        return 0
    width = max(len(r[0]) for r in rows)
    for port, desc in rows:
        print(f"{port:<{width}}  {desc}")
    return 0
