"""Frozen copies of the engine's step path and of the C(r) estimator before issue #12.

These modules are verbatim copies of ``flockenv/sim/{integrate, rng, neighbors, cells,
neighbour_list, simulation, jit, space}.py`` and of
``flockenv/observables/{correlation, _correlation_kernels}.py`` (here ``correlation.py``
and ``correlation_kernels.py``) before the issue's speed-ups; only the imports between
them were made relative. ``bench_sim.py`` imports ``Simulation`` and
``bench_correlation.py`` imports ``speed_correlation_counts`` from here and time them
against the live code in the same run, so a speed-up is a ratio measured on the same
machine under the same load. Not part of the package: do not import it
from ``flockenv`` and do not edit it (except to re-freeze a newer baseline).
"""
