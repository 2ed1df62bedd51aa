r"""The scalar parameters of the step kernels, as one tuple (:class:`KernelParams`).

:attr:`flockenv.sim.SimConfig.kernel_params` builds it from a config; the kernels of
:mod:`flockenv.sim.integrate` take it as their last argument instead of a dozen
positional scalars, so a call site cannot swap two floats of the same type. Numba
passes a named tuple by value and reads its fields at no cost inside the loops.

Every float is a Python ``float`` and ``law`` an ``int``, whatever the config was
built from, so one compiled signature serves every config.
"""

from __future__ import annotations

from typing import NamedTuple


class KernelParams(NamedTuple):
    r"""Scalars of one run that the kernels need (units: length, time as in the config).

    Attributes:
        J: alignment strength :math:`J` (1/time) in :math:`F^{int}_i = -J\sum_j n_{ij}
            (v_i - v_j)`.
        law: speed-control code (:data:`flockenv.sim.config.CONTROL_CODE`: 0 none,
            1 linear, 2 marginal, 3 quartic, 4 external).
        g: stiffness of the linear and quartic laws (1/time).
        lam: amplitude of the marginal law (1/time).
        dt: time step :math:`\Delta t`.
        noise_std: per-component noise standard deviation per step,
            :math:`\sqrt{2 T \Delta t}`.
        r_cut2: squared interaction radius :math:`r_c^2` (length²); ``inf`` for
            topological interactions, where every table entry interacts.
        r_list: Verlet-list radius :math:`r_c + \mathrm{skin}` (length).
        half_skin2: :math:`(\mathrm{skin}/2)^2` (length²): the Verlet list is rebuilt
            once a bird drifted farther than ``skin / 2`` relative to the flock.
        limit2: squared runaway speed :math:`(\mathrm{max\_speed\_factor}\,v_0)^2`
            (speed²); :class:`~flockenv.sim.Simulation` replaces it with the value for
            the largest per-bird :math:`v_{0,i}`.
    """

    J: float
    law: int
    g: float
    lam: float
    dt: float
    noise_std: float
    r_cut2: float
    r_list: float
    half_skin2: float
    limit2: float
