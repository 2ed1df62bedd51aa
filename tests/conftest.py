import os
import shutil
import tempfile

import numpy as np
import pytest

# The test session's own empty cache: a test run never reads what this machine has cached
# (snapshots computed by other code, or by this code under other seeds) and never writes
# into the user's cache. Set at import, before any test module imports flockenv, and
# inherited by the subprocesses that tests start. FLOCKENV_TEST_CACHE names a folder to
# reuse instead (e.g. across reruns while developing); it is then kept.
_OWN = "FLOCKENV_TEST_CACHE" not in os.environ
_CACHE = os.environ.get("FLOCKENV_TEST_CACHE") or tempfile.mkdtemp(prefix="flockenv-test-cache-")
os.environ["FLOCKENV_CACHE"] = _CACHE


def pytest_unconfigure(config):
    if _OWN:
        shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture
def xi_calls(monkeypatch):
    """The calls of the env's ``xi`` pair pass during a test.

    Both of its paths count: all pairs through the env's set-up-once
    ``ExactCorrelationLength.compute`` and the general ``speed_correlation_counts``
    (the FFT estimator). One entry per call, from the fixture's setup on; ``.clear()``
    restarts the count.
    """
    import flockenv.env.flock as flock_module

    calls = []
    real = flock_module.speed_correlation_counts
    real_compute = flock_module.ExactCorrelationLength.compute

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    def counted_compute(self, *args, **kwargs):
        calls.append(1)
        return real_compute(self, *args, **kwargs)

    monkeypatch.setattr(flock_module, "speed_correlation_counts", counted)
    monkeypatch.setattr(flock_module.ExactCorrelationLength, "compute", counted_compute)
    return calls


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_positions(rng, n, box):
    return rng.random((n, 3)) * np.asarray(box, dtype=np.float64)
