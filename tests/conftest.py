import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_positions(rng, n, box):
    return rng.random((n, 3)) * np.asarray(box, dtype=np.float64)
