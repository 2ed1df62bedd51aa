"""Simulation core: numba kernels, state and validated parameters (imports numpy/numba only).

Public names: :class:`SimConfig`, :class:`Simulation`, :class:`SimState`,
:class:`ConfigError`, :class:`SimulationUnstableError`.
"""

from flockenv.sim.config import CONTROLS, ConfigError, SimConfig
from flockenv.sim.simulation import Simulation, SimulationUnstableError
from flockenv.sim.state import SimState, initial_state, lattice_positions

__all__ = [
    "CONTROLS",
    "ConfigError",
    "SimConfig",
    "SimState",
    "Simulation",
    "SimulationUnstableError",
    "initial_state",
    "lattice_positions",
]
