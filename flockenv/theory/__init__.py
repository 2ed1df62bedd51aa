"""Analytic predictions of the paper for linear and marginal speed control.

Linear control (paper eqs. 4-10) lives in :mod:`flockenv.theory.linear`, marginal control
(eq. 11 and the marginal mean-speed law) in :mod:`flockenv.theory.marginal`. This package
depends on numpy and scipy only.
"""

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
