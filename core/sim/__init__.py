"""The simulated scanner: sample objects, the physically based simulator, simulated session folders.

``docs/simulator.md`` describes the physics and the catalogue.
"""

from core.sim.lights import parse_lights
from core.sim.objects import OBJECTS, SampleObject, load_object
from core.sim.reference import reference_object
from core.sim.simsession import make_simulator, simulate_session, simulate_session_job
from core.sim.simulator import SimOptions, Simulator

__all__ = ["OBJECTS", "SampleObject", "SimOptions", "Simulator", "load_object", "make_simulator", "parse_lights",
           "reference_object", "simulate_session", "simulate_session_job"]
