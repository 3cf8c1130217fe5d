"""The Grbl emulator's EEPROM bytes, laid out and checksummed as Grbl 1.1h does (``settings.h``, ``eeprom.c``).

Mixed into :class:`hardware.grbl_emulator.GrblEmulator`, whose settings, offsets, startup lines and
build info stay the working copy; the bytes decide two things seen on Grbl 1.1h's own code: a blank
chip (the first power-up hangs in ``settings_init()``, the next one reports its startup lines
``>:error:7``) and ``$Nn=`` past the two startup lines (81 bytes written over whatever lies at
``768 + 81 n``, wrapping at 1 KiB).  Grbl's checksum ``(c << 1) || (c >> 7)`` sees little: a record
whose checksum still holds takes the bytes.  docs/hardware.md, "Checked against the real firmware
(round 10)".
"""

from __future__ import annotations

import struct

import numpy as np

from hardware.grbl_codes import FIRMWARE_SETTINGS

SIZE = 1024
VERSION_BYTE = 10                       # settings.h SETTINGS_VERSION
ADDR_GLOBAL, ADDR_PARAMETERS, ADDR_STARTUP, ADDR_BUILD = 1, 512, 768, 942
LINE = 80                               # LINE_BUFFER_SIZE: a stored line's bytes, then its checksum
#: settings_t packed as avr-gcc lays it out: 4 x 3 floats, 5 bytes, 4 floats, flags, $23, $24, $25, $26, $27
SETTINGS_FMT = "<12f5B4f2B2fHf"
RECORDS = ["G54", "G55", "G56", "G57", "G58", "G59", "G28", "G30"]   # the offsets' order in EEPROM
_FLAG_BITS = {13: 0, 32: 1, 4: 2, 21: 3, 22: 4, 20: 5, 5: 6, 6: 7}   # settings.h BIT_*


def checksum(data: bytes) -> int:
    """eeprom.c's checksum: ``c = (c << 1) || (c >> 7)`` (0 or 1), then ``c += byte``; 0..255."""
    c = 0
    for b in data:
        c = ((1 if c else 0) + b) & 0xFF
    return c


def pack_settings(s: dict[int, float]) -> bytes:
    """settings_t of the ``$`` settings (acceleration in mm/min^2, max travel negative, as stored)."""
    flags = sum(1 << bit for n, bit in _FLAG_BITS.items() if s[n])
    axes = [s[100 + 10 * k + i] * (3600.0 if k == 2 else -1.0 if k == 3 else 1.0) for k in range(4) for i in range(3)]
    return struct.pack(SETTINGS_FMT, *axes, *(int(s[n]) for n in (0, 2, 3, 1, 10)), s[11], s[12], s[30], s[31],
                       flags, int(s[23]), s[24], s[25], int(s[26]), s[27])


def unpack_settings(raw: bytes) -> dict[int, float]:
    """The ``$`` settings of a settings_t (see :func:`pack_settings`)."""
    v = struct.unpack(SETTINGS_FMT, raw)
    s = {100 + 10 * k + i: float(v[3 * k + i]) / (3600.0 if k == 2 else -1.0 if k == 3 else 1.0)
         for k in range(4) for i in range(3)}
    s.update({n: float(x) for n, x in zip((0, 2, 3, 1, 10), v[12:17], strict=True)})
    s.update({11: float(v[17]), 12: float(v[18]), 30: float(v[19]), 31: float(v[20])})
    s.update({n: float(v[21] >> bit & 1) for n, bit in _FLAG_BITS.items()})
    s.update({23: float(v[22]), 24: float(v[23]), 25: float(v[24]), 26: float(v[25]), 27: float(v[26])})
    return s


def _line_bytes(text: str) -> bytes:
    return text.encode("ascii", "replace")[:LINE - 1].ljust(LINE, b"\0")


class EmulatorEeprom:
    """Blank chip and stray ``$Nn=`` writes of the emulator (see the module docstring)."""

    # state provided by GrblEmulator
    settings: dict[int, float]
    coords: list[np.ndarray]
    startup: list[str]
    build_info: str

    def _init_eeprom(self, *, blank: bool) -> None:
        self.eeprom_lost: set[str] = set()   # records Grbl will read as lost: "G54".., "N0", "N1", "I"
        self._blank_boot = bool(blank)       # the next power-up finds no valid settings: it hangs
        self._boot_settings: dict[int, float] | None = None   # settings the next power-up reads
        self.hung = False                    # this power-up hangs in settings_init()

    def blank_eeprom(self) -> None:
        """For tests: the EEPROM is blank from the next power-up on (a new chip, a chip erase)."""
        self._init_eeprom(blank=True)

    def _power_up_eeprom(self) -> bool:
        """settings_init() at a power-up; True when it hangs (the power-up then stays silent and deaf)."""
        self.hung = self._blank_boot
        if self._blank_boot:                 # settings_restore(SETTINGS_RESTORE_ALL) over 0xFF, then the hang
            self.settings = dict(FIRMWARE_SETTINGS)
            self.coords = [np.zeros(3) for _ in range(8)]
            self._restore_lines(bytearray(b"\xff" * SIZE))
            self._blank_boot = False
        elif self._boot_settings is not None:
            self.settings = self._boot_settings
        self._boot_settings = None
        return self.hung

    def _restore_lines(self, base: bytearray | None = None) -> None:
        """settings_restore()'s startup lines and build info: a 0 and its "checksum" 0 at the record's first
        two bytes, the real checksum byte 80 further left as it was."""
        self._rewrite([(a, b"\0\0") for a in (ADDR_STARTUP, ADDR_STARTUP + LINE + 1, ADDR_BUILD)], base)

    def _image(self, base: bytearray | None = None) -> bytearray:
        """The EEPROM's bytes (over ``base``, 0xFF by default): version, settings, offsets, lines, build info."""
        img = bytearray(b"\xff" * SIZE) if base is None else base
        img[0] = VERSION_BYTE

        def put(addr: int, data: bytes, ok: bool = True) -> None:
            for i, b in enumerate(data + bytes([checksum(data) ^ (0 if ok else 0xFF)])):
                img[(addr + i) % SIZE] = b
        put(ADDR_GLOBAL, pack_settings(self.settings))
        for i, c in enumerate(self.coords):
            put(ADDR_PARAMETERS + 13 * i, np.asarray(c, dtype="<f4").tobytes(), RECORDS[i] not in self.eeprom_lost)
        if base is None:
            for j, text in enumerate(self.startup):
                put(ADDR_STARTUP + (LINE + 1) * j, _line_bytes(text), f"N{j}" not in self.eeprom_lost)
            put(ADDR_BUILD, _line_bytes(self.build_info), "I" not in self.eeprom_lost)
        return img

    def _stray_startup_write(self, index: int, text: str) -> None:
        """``$Nn=text`` with ``n`` > 1: the 81 bytes land at ``(768 + 81 n) mod 1024``."""
        data = _line_bytes(text)
        self._rewrite([(ADDR_STARTUP + (LINE + 1) * index, data + bytes([checksum(data)]))])

    def _rewrite(self, writes: list[tuple[int, bytes]], base: bytearray | None = None) -> None:
        """Write ``writes`` (address, bytes; wrapping at 1 KiB) into the EEPROM, then read every record as
        Grbl will: a checksum that fails marks it lost, one that holds takes the bytes."""
        img = self._image(base)
        for addr, data in writes:
            for i, b in enumerate(data):
                img[(addr + i) % SIZE] = b

        def get(addr: int, size: int) -> bytes | None:
            raw = bytes(img[(addr + i) % SIZE] for i in range(size))
            return raw if checksum(raw) == img[(addr + size) % SIZE] else None
        raw = get(ADDR_GLOBAL, struct.calcsize(SETTINGS_FMT))
        if img[0] != VERSION_BYTE or raw is None:
            self._blank_boot = True
        elif raw != pack_settings(self.settings):
            self._boot_settings = unpack_settings(raw)
        for i, name in enumerate(RECORDS):
            got = get(ADDR_PARAMETERS + 13 * i, 12)
            if got is None:
                self.eeprom_lost.add(name)
            else:
                self.coords[i] = np.frombuffer(got, dtype="<f4").astype(np.float64)
        for key, addr in (("N0", ADDR_STARTUP), ("N1", ADDR_STARTUP + LINE + 1), ("I", ADDR_BUILD)):
            got = get(addr, LINE)
            if got is None:
                self.eeprom_lost.add(key)
                continue
            self.eeprom_lost.discard(key)
            text = got.split(b"\0")[0].decode("latin-1")      # printed back byte for byte
            if key == "I":
                self.build_info = text
            else:
                self.startup[int(key[1])] = text

    def _read_lost(self, name: str) -> bool:
        """Grbl reads record ``name``: True if it is lost, which also restores it (zeros, an empty line)."""
        if name not in self.eeprom_lost:
            return False
        self.eeprom_lost.discard(name)
        if name in RECORDS:
            self.coords[RECORDS.index(name)] = np.zeros(3)
        elif name == "I":
            self.build_info = ""
        else:
            self.startup[int(name[1])] = ""
        return True
