"""Research diagnostics of the learning task (scripts, not commands of ``flockenv``).

* :mod:`agents.diagnostics.credit` -- what a per-bird reward can tell a bird about its
  action: kick response, credit spread and memory, gradient checks
  (``python -m agents.diagnostics.credit``).
"""
