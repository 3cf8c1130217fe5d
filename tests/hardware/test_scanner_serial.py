"""The scanner serial driver against the scanner emulator over a real pty."""

from __future__ import annotations

import time

import numpy as np
import pytest

from core.errors import Cancelled
from hardware import scanner_frames as fr
from hardware.errors import CommandRefused, DeviceTimeout, Disconnected, ProtocolError
from hardware.protocols import Scanner


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def test_frames_round_trip_and_detect_corruption() -> None:
    col = np.array([[1.5, np.nan, -0.0], [3.25e-20, np.inf, 7.0]], dtype=np.float32)
    data = b"\xff\x00noise" + fr.encode_column(9, 2, 17, col) + fr.encode(b"R", 10, b"HOMED")
    reader = fr.FrameReader()
    frames = reader.feed(data[:7]) + reader.feed(data[7:20]) + reader.feed(data[20:])
    assert [f.kind for f in frames] == [b"C", b"R"] and reader.skipped == 7
    rev, k, got = fr.decode_column(frames[0].payload)
    assert (rev, k) == (2, 17) and np.array_equal(_bits(got), _bits(col))
    bad = bytearray(fr.encode(b"R", 3, b"HOMED"))
    bad[13] ^= 1
    assert isinstance(fr.FrameReader().feed(bytes(bad))[0], fr.BadFrame)


def test_identify_home_and_revolutions_are_bit_identical(scanner_emulator, serial_scanner, source) -> None:
    emu = scanner_emulator()
    sc = serial_scanner(emu)
    assert isinstance(sc, Scanner)
    info = sc.identify()
    assert (info.width, info.height, info.n_lights) == (64, 32, 60) and info.serial == "EMU-0001"
    with pytest.raises(CommandRefused, match="not homed") as e:
        sc.range_revolution().wait(1.0)
    assert e.value.code == fr.ERR_NOT_HOMED
    sc.home().wait(1.0)
    cols: list[int] = []
    progress: list[float] = []
    st = sc.range_revolution(on_column=lambda k, c: cols.append(k))
    st.add_progress_callback(progress.append)
    rng = st.wait(2.0)
    assert rng.dtype == np.float32 and rng.shape == (32, 64, 3)
    assert np.array_equal(_bits(rng), _bits(source.range_image()))   # NaNs included, bit for bit
    # the progress callback joins a running revolution: it sees column steps of 1/64 up to 1
    steps = np.array(progress) * 64
    assert cols == list(range(64)) and progress[-1] == 1.0 and len(progress) >= 32
    assert np.allclose(steps, np.round(steps)) and np.all(np.diff(steps) >= 0)   # (finishing repeats 1.0)
    tex = sc.texture_revolution(11).wait(2.0)
    assert np.array_equal(_bits(tex), _bits(source.texture(11)))
    assert sc.bad_frames == 0


def test_bad_light_is_refused(scanner_emulator, serial_scanner) -> None:
    sc = serial_scanner(scanner_emulator())
    sc.home().wait(1.0)
    with pytest.raises(CommandRefused) as e:
        sc.texture_revolution(60).wait(1.0)
    assert e.value.code == fr.ERR_BAD_ARGUMENT


def test_corrupted_frame_is_a_protocol_error_and_the_next_revolution_works(scanner_emulator, serial_scanner,
                                                                           source) -> None:
    emu = scanner_emulator(faults="corrupt@1.20")
    sc = serial_scanner(emu)
    sc.home().wait(1.0)
    with pytest.raises(ProtocolError, match="CRC-32"):
        sc.range_revolution().wait(2.0)
    assert sc.bad_frames == 1
    again = sc.range_revolution().wait(2.0)
    assert np.array_equal(_bits(again), _bits(source.range_image()))


def test_garbage_between_frames_is_skipped(scanner_emulator, serial_scanner, source) -> None:
    sc = serial_scanner(scanner_emulator(faults="garbage@1.3,garbage@1.40"))
    sc.home().wait(1.0)
    img = sc.texture_revolution(2).wait(2.0)
    assert np.array_equal(_bits(img), _bits(source.texture(2)))
    assert sc.skipped_bytes >= 60        # 2 x 40 noise bytes, minus any that looked like a frame start


def test_silence_times_out_within_column_timeout(scanner_emulator, serial_scanner) -> None:
    sc = serial_scanner(scanner_emulator(faults="silence@1.30"), column_timeout=0.2)
    sc.home().wait(1.0)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="no column for 0.2 s.*got 30 of 64"):
        sc.range_revolution().wait(2.0)
    assert time.monotonic() - t0 < 0.8


def test_disconnect_mid_revolution(scanner_emulator, serial_scanner) -> None:
    sc = serial_scanner(scanner_emulator(faults="disconnect@2.10"))
    sc.home().wait(1.0)
    sc.range_revolution().wait(2.0)
    with pytest.raises(Disconnected, match="serial line"):
        sc.texture_revolution(0).wait(2.0)
    with pytest.raises(Disconnected):
        sc.texture_revolution(1).wait(1.0)


def test_head_fault_is_reported(scanner_emulator, serial_scanner) -> None:
    sc = serial_scanner(scanner_emulator(faults="alarm@1.5"))
    sc.home().wait(1.0)
    with pytest.raises(CommandRefused, match="hardware fault") as e:
        sc.range_revolution().wait(2.0)
    assert e.value.code == fr.ERR_HARDWARE


def test_abort_cancels_and_the_head_stops(scanner_emulator, serial_scanner, source) -> None:
    emu = scanner_emulator(column_period_s=0.01)       # 64 columns: 0.64 s
    sc = serial_scanner(emu)
    sc.home().wait(1.0)
    st = sc.range_revolution()
    time.sleep(0.1)
    sc.abort()
    with pytest.raises(Cancelled, match="aborted"):
        st.wait(1.0)
    time.sleep(0.05)
    assert emu._image is None and "ABORT" in emu.commands
    # the head accepts the next revolution at once
    assert np.array_equal(_bits(sc.range_revolution().wait(2.0)), _bits(source.range_image()))


def test_second_operation_while_busy_fails_fast(scanner_emulator, serial_scanner) -> None:
    sc = serial_scanner(scanner_emulator(column_period_s=0.005))
    sc.home().wait(1.0)
    first = sc.range_revolution()
    with pytest.raises(Exception, match="busy with range revolution"):
        sc.texture_revolution(0).wait(0.5)
    first.wait(2.0)
