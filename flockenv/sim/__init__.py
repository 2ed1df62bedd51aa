"""Simulation core: numba kernels, state and validated parameters (imports numpy/numba only).

Public names: :class:`SimConfig`, :class:`Simulation`, :class:`SimState`,
:class:`ConfigError`, :class:`SimulationUnstableError`, and :class:`NeighbourList`,
the neighbour list a :class:`Simulation` owns and lends read-only
(``sim.neighbours``) to the env's features and the observables
(:mod:`flockenv.sim.neighbour_list`); :class:`BatchSimulation`, many independent
flocks stepped in one kernel call, each bitwise its own ``Simulation``
(:mod:`flockenv.sim.batch`), and its :class:`BatchSimulationUnstableError`.
"""

from flockenv.sim.batch import BatchSimulation, BatchSimulationUnstableError
from flockenv.sim.config import CONTROLS, ConfigError, SimConfig
from flockenv.sim.neighbour_list import NeighbourList
from flockenv.sim.params import KernelParams
from flockenv.sim.simulation import Simulation, SimulationUnstableError
from flockenv.sim.state import SimState, initial_state, lattice_positions

__all__ = [
    "CONTROLS",
    "BatchSimulation",
    "BatchSimulationUnstableError",
    "ConfigError",
    "KernelParams",
    "NeighbourList",
    "SimConfig",
    "SimState",
    "Simulation",
    "SimulationUnstableError",
    "initial_state",
    "lattice_positions",
]
