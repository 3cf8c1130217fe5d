"""One exception hierarchy for the whole product.

``core`` and ``hardware`` raise these; the CLI and the GUI show them through
one place.  Every message says what is wrong and, where it helps, what to do
next.
"""

from __future__ import annotations

from pathlib import Path


class ReflectScanError(Exception):
    """Base of every error the product raises on purpose."""


class InvalidInput(ReflectScanError):
    """A parameter, option or file given by the user cannot be used.

    ``param`` names the parameter(s), comma-separated (``"th1_deg"``, ``"view"``,
    ``"out"``...): a front end names its own option for it (the CLI prefixes ``--th1``).
    """

    def __init__(self, message: str, *, param: str | None = None):
        super().__init__(message)
        self.param = param


class InvalidSession(ReflectScanError):
    """A scan session folder does not follow the contract.

    Parameters
    ----------
    path : path of the offending file or folder.
    problem : what is wrong with it, in one sentence.
    """

    def __init__(self, path: str | Path, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class InvalidRig(InvalidInput):
    """A rig description is incomplete or inconsistent."""


class Cancelled(ReflectScanError):
    """A long job was stopped by the operator; nothing half-written remains."""


class ResultsMismatch(InvalidSession):
    """A results folder's maps were estimated on other geometry (another range scan or rig) than its session's
    (``core.session.provenance``): they are not used."""
