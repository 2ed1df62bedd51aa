"""Analytic predictions of the paper for linear and marginal speed control.

Linear control (paper eqs. 4-10) lives in :mod:`flockenv.theory.linear`, marginal control
(eq. 11 and the marginal mean-speed law) in :mod:`flockenv.theory.marginal`, the expected
eq. (15)/(17) ``C(r)`` and ``xi`` of the Gaussian speed field on the lattice (massless
reference, linear control, the Hartree closure of marginal control) in
:mod:`flockenv.theory.field`. The package depends on numpy and scipy, and ``field`` on
:func:`flockenv.observables.correlation.correlation_length` (the same eq. 17 code path).
"""

from flockenv.theory.field import (
    WATSON_W,
    lattice_correlation_length,
    lattice_laplacian_eigenvalues,
    lattice_speed_correlation,
    lattice_speed_covariance,
    lattice_speed_variance,
    linear_lattice_correlation_length,
    marginal_correlation_length,
    marginal_drift,
    marginal_effective_stiffness,
    marginal_speed_shift,
    marginal_xi_ratio,
    massless_correlation_length,
    watson_integral,
)
from flockenv.theory.linear import (
    linear_bulk_correlation_length,
    linear_control_window,
    linear_mean_speed_moments,
    linear_mean_speed_pdf,
    linear_typical_speed,
    linear_window_is_open,
    linear_window_min_size,
)
from flockenv.theory.marginal import (
    marginal_crossover_size,
    marginal_mean_speed_moments,
    marginal_mean_speed_pdf,
    marginal_typical_speed,
)

__all__ = [
    "WATSON_W",
    "lattice_correlation_length",
    "lattice_laplacian_eigenvalues",
    "lattice_speed_correlation",
    "lattice_speed_covariance",
    "lattice_speed_variance",
    "linear_lattice_correlation_length",
    "marginal_correlation_length",
    "marginal_drift",
    "marginal_effective_stiffness",
    "marginal_speed_shift",
    "marginal_xi_ratio",
    "massless_correlation_length",
    "watson_integral",
    "linear_bulk_correlation_length",
    "linear_control_window",
    "linear_mean_speed_moments",
    "linear_mean_speed_pdf",
    "linear_typical_speed",
    "linear_window_is_open",
    "linear_window_min_size",
    "marginal_crossover_size",
    "marginal_mean_speed_moments",
    "marginal_mean_speed_pdf",
    "marginal_typical_speed",
]
