"""Session folders: the contract's reading, validation and atomic writing; images, the rig, results.

The lowest layer of ``core``: it knows the folder (``docs/session_format.md``),
not the method.
"""

from core.session.atomic import check_output_file, parent_problem
from core.session.folder import MANIFEST, RESULT_MAPS, RGB, Maps, Session
from core.session.images import read_channels, read_uint8, write_exr, write_png
from core.session.opening import copy_job, open_job
from core.session.outputs import refuse_session_files
from core.session.pixels import estimate_mask, fill_nearest, known_pixels, srgb_decode, srgb_encode, to_uint8, to_uint16
from core.session.provenance import check_inputs, inputs_record, require_inputs
from core.session.results import (
                                  RESERVED,
                                  check_results_name,
                                  check_results_target,
                                  make_temp,
                                  publish,
                                  read_summary,
                                  write_results,
)
from core.session.rig import Rig, is_periodic, rotation_y

__all__ = ["MANIFEST", "RESERVED", "RESULT_MAPS", "RGB", "Maps", "Rig", "Session",
           "check_inputs", "check_output_file", "check_results_name", "copy_job", "inputs_record", "open_job",
           "check_results_target", "parent_problem", "require_inputs",
           "estimate_mask", "fill_nearest", "is_periodic", "known_pixels", "make_temp", "publish", "read_channels",
           "read_summary", "read_uint8", "refuse_session_files",
           "rotation_y", "srgb_decode", "srgb_encode", "to_uint8", "to_uint16", "write_exr", "write_results",
           "write_png"]
