"""Simulation: seeded streams, the integer-step schedule, truth and sensors, the runner."""

from beliefsim.sim.runner import run, run_filter
from beliefsim.sim.streams import Streams, make_streams
from beliefsim.sim.truth import Simulation, simulate

__all__ = ["Simulation", "Streams", "make_streams", "run", "run_filter", "simulate"]
