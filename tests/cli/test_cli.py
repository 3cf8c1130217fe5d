"""The ``reflectscan`` command line: discovery, --help, exit codes and one-line errors."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pkgutil
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import reflectscan.commands
from core.session import Session
from reflectscan import __version__
from reflectscan.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """The subparsers as the CLI builds them."""
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def required_dummies(p: argparse.ArgumentParser) -> list[str]:
    """Arguments that satisfy every required positional and option of ``p`` (values are not checked)."""
    args: list[str] = []
    for a in p._actions:
        value = str(next(iter(a.choices))) if a.choices else "x"
        if a.option_strings and a.required:
            args += [a.option_strings[0]] + ([value] if a.nargs != 0 else [])
        elif not a.option_strings and a.nargs not in ("?", "*", argparse.SUPPRESS):
            args.append(value)
    return args


def command_modules() -> list:
    return [importlib.import_module(f"reflectscan.commands.{m.name}")
            for m in pkgutil.iter_modules(reflectscan.commands.__path__) if not m.name.startswith("_")]


def test_every_command_module_is_discovered_and_complete():
    mods = command_modules()
    assert mods, "no command module found"
    for mod in mods:
        for attr in ("NAME", "HELP", "ORDER", "add_arguments", "run"):
            assert hasattr(mod, attr), f"{mod.__name__} lacks {attr}"
        assert isinstance(mod.HELP, str) and mod.HELP and "\n" not in mod.HELP
    assert sorted(subcommands()) == sorted(m.NAME for m in mods)
    assert "info" in subcommands()


def test_commands_are_listed_in_their_order(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    mods = sorted(command_modules(), key=lambda m: m.ORDER)
    # a long name (argparse puts its help on the next line) ends the line instead of a space
    positions = [re.search(rf"^    {re.escape(m.NAME)}( |$)", out, re.M).start() for m in mods]
    assert positions == sorted(positions)


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_subcommand_answers_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: reflectscan {name}")
    assert subcommands()[name].description in " ".join(out.split())


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_an_unknown_option_is_exit_2_with_one_line(name, capsys):
    """Required arguments get a dummy value, so that the unknown option is what is wrong."""
    with pytest.raises(SystemExit) as e:
        main([name, *required_dummies(subcommands()[name]), "--no-such-option"])
    assert e.value.code == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"reflectscan {name}: error: ")
    assert "--no-such-option" in lines[0]


def test_an_unknown_command_is_exit_2_with_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["frobnicate"])
    assert e.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "invalid choice: 'frobnicate'" in lines[0]


def test_a_missing_argument_is_exit_2_with_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["info"])
    assert e.value.code == 2
    assert capsys.readouterr().err.strip() == "reflectscan info: error: the following arguments are required: DIR"


def test_no_command_is_exit_2(capsys):
    assert main([]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "usage: reflectscan" in cap.err


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"reflectscan {__version__}"


def test_the_installed_script_exits_2_without_a_command(cli_process):
    r = cli_process(timeout=60)
    assert r.code == 2 and r.out == ""
    assert "usage: reflectscan" in r.err and "Traceback" not in r.err
    r = cli_process("--bogus", timeout=60)
    assert r.code == 2
    assert r.err.strip() == "reflectscan: error: unrecognized arguments: --bogus"


def test_python_dash_m_runs_the_same_cli(tmp_path, cli_process):
    r = cli_process("info", str(tmp_path / "x"), timeout=60)
    assert r.code == 2
    assert r.err.strip() == f"reflectscan info: error: {tmp_path / 'x'}: does not exist"


def test_importing_the_cli_does_not_load_qt():
    code = ("import sys, reflectscan.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('PySide6', 'pyvistaqt', 'superqt') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("argv, heavy", [(["emulate", "--help"], []), (["ports", "--bogus"], []),
                                         (["--help"], ["core.estimation", "core.session", "numpy"])])
def test_a_command_imports_its_own_module_only(argv, heavy):
    """``emulate`` and ``ports`` need no numerics: they took 1.6 s to start, importing every command's."""
    code = (f"import sys, reflectscan.cli as c\ntry:\n    c.main({argv!r})\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numpy', 'core.estimation', 'core.session') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.stdout.strip().splitlines()[-1] == repr(sorted(heavy)), r.stderr


@pytest.mark.parametrize("size", [(32, 16), pytest.param(None, marks=pytest.mark.slow)])
def test_make_run_script_exits_0_without_a_display(tmp_path, size):
    """scripts/run.sh (``make run``) without a display runs what is built and exits 0, small and at the
    README's own default size (256 x 128: its estimate once failed the render that follows)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "REFLECTSCAN_DEMO_SIZE")}
    env.update(REFLECTSCAN_DEMO_OUT=str(tmp_path / "demo"))
    if size is not None:
        env["REFLECTSCAN_DEMO_SIZE"] = f"{size[0]}x{size[1]}"
    r = subprocess.run(["bash", str(ROOT / "scripts" / "run.sh")], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    if "simulate" in subcommands():
        s = Session.open(tmp_path / "demo")
        assert (s.width, s.height) == (size or (256, 128))
        selected = s.selection()["lights"]
        assert len(selected) > 0 and s.lights == sorted(selected)    # captured exactly the selection
        assert f"session   {tmp_path / 'demo'}" in r.stdout
        if "estimate" in subcommands():
            assert s.maps("results").exists()
            # no albedo below 0: at 256 x 128 the specular removal took a lobe fitted under a cast
            # shadow the range mesh misses out of the duck's head, leaving -0.83
            assert float(np.nanmin(s.maps("results").albedo)) >= 0.0
    else:
        assert "'simulate' command is not built yet" in r.stderr


def test_every_command_reports_what_it_wrote_on_stdout_and_progress_on_stderr(tmp_path, capsys):
    """One stream rule: results and 'wrote ...' lines on stdout; progress and errors on stderr."""
    from reflectscan.cli import main as cli

    s = tmp_path / "s"
    steps = [["simulate", "sphere", "--out", str(s), "--size", "32x16", "--lights", "26,29,33"],
             ["estimate", str(s), "--method", "conventional"],
             ["render", str(s), "--light", "0,0,200", "--out", str(tmp_path / "r.png"), "--size", "32x32"],
             ["export", str(s), "--format", "ply", "--out", str(tmp_path / "m.ply")],
             ["select", str(s)]]
    for argv in steps:
        assert cli(argv) == 0, argv
        out, err = capsys.readouterr()
        assert "wrote " in out, (argv, out, err)
        assert "wrote " not in err, (argv, err)


def test_scan_takes_the_same_device_specs_as_the_window(tmp_path, capsys):
    """``--scanner sim`` (the duck), as in ``gui``; a malformed spec names the option."""
    from reflectscan.cli import main as cli

    out = tmp_path / "s"
    assert cli(["scan", "--scanner", "sim", "--size", "16x8", "--lights", "1,2", "--out", str(out)]) == 0
    manifest = json.loads((out / "session.json").read_text())
    assert manifest["object"]["name"] == "duck" and len(manifest["textures"]) == 2
    capsys.readouterr()
    assert cli(["scan", "--scanner", "usb:1", "--size", "16x8", "--out", str(tmp_path / "t")]) == 2
    assert "--scanner" in capsys.readouterr().err
    assert cli(["scan", "--scanner", "sim", "--mover", "sim:duck", "--size", "16x8", "--out", str(tmp_path / "u")]) == 2
    assert "--mover" in capsys.readouterr().err


def test_one_smallest_size_for_every_command(tmp_path, capsys):
    from reflectscan.cli import main as cli
    from reflectscan.options import MIN_SIZE

    s = tmp_path / "s"
    w, h = MIN_SIZE
    assert cli(["simulate", "duck", "--out", str(s), "--size", f"{w}x{h}", "--lights", "26,29"]) == 0
    assert cli(["estimate", str(s), "--method", "conventional"]) == 0
    assert cli(["render", str(s), "--light", "0,0,200", "--size", f"{w}x{h}", "--out", str(tmp_path / "r.png")]) == 0
    capsys.readouterr()
    for argv in (["simulate", "sphere", "--out", str(tmp_path / "x"), "--size", f"{w - 1}x{h}"],
                 ["render", str(s), "--light", "0,0,200", "--size", f"{w}x{h - 1}", "--out", str(tmp_path / "q.png")]):
        assert cli(argv) == 2
        assert "--size" in capsys.readouterr().err


def test_core_errors_name_their_parameter_and_the_cli_names_the_option():
    """Core says which parameter is wrong (``param``); the CLI names its option for it, once."""
    from core.errors import InvalidInput
    from reflectscan.cli import _with_option

    assert _with_option(InvalidInput("view angle must be finite", param="view")) == "--view: view angle must be finite"
    assert _with_option(InvalidInput("fit_below_deg 3 out of range", param="fit_below_deg")).startswith("--fit-below: ")
    assert _with_option(InvalidInput("th2 > th1", param="th1_deg,th2_deg")) == "--th1 and --th2: th2 > th1"
    assert _with_option(InvalidInput("--out x: is a folder", param="out")) == "--out x: is a folder"
    assert _with_option(InvalidInput("no param")) == "no param"


def test_the_command_ignores_ctrl_c_once_it_has_finished(tmp_path):
    """After ``main`` returned (or argparse exited), a Ctrl-C while the interpreter shuts down must
    not kill the process by the default SIGINT action (exit -2, no message): it is ignored, which
    Python keeps through finalization, and the exit code stays the command's."""
    import subprocess
    import sys
    code = ("import signal, sys\n"
            "from reflectscan.cli import entry\n"
            "sys.argv = ['reflectscan'] + sys.argv[1:]\n"
            "try:\n"
            "    rc = entry()\n"
            "except SystemExit as e:\n"
            "    rc = e.code\n"
            "print(rc, signal.getsignal(signal.SIGINT) is signal.SIG_IGN)\n")
    for args in (["info", str(tmp_path / "missing")], ["--version"]):
        r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)
        assert r.stdout.split()[-2:] in (["2", "True"], ["0", "True"]), (args, r.stdout, r.stderr)
    r = subprocess.run([sys.executable, "-m", "reflectscan", "info", str(tmp_path / "missing")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "error" in r.stderr


def test_a_ctrl_c_while_the_interpreter_shuts_down_leaves_the_exit_code(tmp_path):
    """The case itself: an object whose finalizer runs while Python unloads its modules (as
    numpy's and embree's do) gets a SIGINT; without ``entry`` leaving SIGINT ignored, the default
    action, which Python puts back by then, killed the process with exit -2 and no message."""
    import signal
    import subprocess
    import sys
    code = ("import sys, time\n"
            "class Slow:\n"
            "    def __del__(self):\n"
            "        sys.stderr.write('finalizing\\n'); sys.stderr.flush(); time.sleep(2)\n"
            "keep = Slow()\n"
            "from reflectscan.cli import entry\n"
            "sys.argv = ['reflectscan', 'info', sys.argv[1]]\n"
            "rc = entry()\n"
            "sys.stderr.write('returned\\n'); sys.stderr.flush()\n"
            "sys.exit(rc)\n")
    with subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "missing")], stderr=subprocess.PIPE,
                          text=True) as p:
        assert p.stderr is not None
        lines = []
        while not lines or lines[-1].strip() != "finalizing":
            line = p.stderr.readline()
            assert line, "".join(lines)
            lines.append(line)
        time.sleep(0.3)
        p.send_signal(signal.SIGINT)
        lines.append(p.stderr.read())
        p.wait(timeout=60)
    assert "returned\n" in lines
    assert p.returncode == 2, "".join(lines)

