"""The reproduction report of ``reflectscan report``: the paper's experiments as one HTML page.

- :mod:`reflectscan.report.provenance`: commit, machine and versions (also used by ``bench/run.py``).
- :mod:`reflectscan.report.experiments`: simulate or read each object, select, estimate, render.
- :mod:`reflectscan.report.sweep`: thresholds and panel against coverage, lights and error.
- :mod:`reflectscan.report.figures`: matplotlib figures as embedded PNG.
- :mod:`reflectscan.report.html`: the self-contained page.

Imported lazily by the command: matplotlib is loaded only when a report is made.
"""
