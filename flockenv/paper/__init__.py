"""Reproduction of the paper's Figs. 3 and 4 from sweeps (``flockenv reproduce``).

* :mod:`flockenv.paper.analysis`: tables (xi vs L, s vs N, P(s), single-bird speeds).
* :mod:`flockenv.paper.claims`: claims (a)-(d) of issue 5, measured with stated tests.
* :mod:`flockenv.paper.figures`: the PNGs.
* :mod:`flockenv.paper.reproduce`: ``main(argv)`` of ``flockenv reproduce``.
"""
