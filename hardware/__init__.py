"""Device interfaces, serial drivers and simulated devices (no Qt).

``protocols`` (what a scanner and a light mover do), ``status`` (the object
every operation returns at once), ``errors`` (timeout, disconnected, alarm,
protocol error), the GRBL 1.1 light-mover driver ``grbl`` and the scanner
driver ``scanner_serial``, their pty emulators, and the in-process
``sim_devices``.  See ``docs/hardware.md``.
"""
