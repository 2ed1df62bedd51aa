"""Observables of flock snapshots: pure functions and freud-style ``compute()`` classes.

Everything here works on saved ``(pos, vel, box)`` arrays as well as on a live
:class:`flockenv.sim.Simulation`. Functions of the interaction network take an
optional ``neighbours=`` list: pass ``sim.neighbours`` (the list the simulation owns
and its step uses) to avoid building another; a bare snapshot gets its own.
Layering: this package imports only :mod:`flockenv.sim`, numpy and numba.
"""

from flockenv.observables.correlation import (
    MIN_PAIRS,
    ExactCorrelationLength,
    SpeedCorrelation,
    correlation_length,
    scalar_correlation_counts,
    speed_correlation,
    speed_correlation_counts,
    speed_fluctuations,
)
from flockenv.observables.leave_one_out import (
    LeaveOneOutXi,
    leave_one_out_xi,
    leave_one_out_xi_bruteforce,
)
from flockenv.observables.order import (
    adjacency,
    energy,
    mean_speed,
    neighbour_count_distribution,
    neighbour_counts,
    polarization,
    speed_potential,
    speeds,
)

__all__ = [
    "MIN_PAIRS",
    "ExactCorrelationLength",
    "LeaveOneOutXi",
    "SpeedCorrelation",
    "adjacency",
    "correlation_length",
    "energy",
    "leave_one_out_xi",
    "leave_one_out_xi_bruteforce",
    "mean_speed",
    "neighbour_count_distribution",
    "neighbour_counts",
    "polarization",
    "scalar_correlation_counts",
    "speed_correlation",
    "speed_correlation_counts",
    "speed_fluctuations",
    "speed_potential",
    "speeds",
]
