import pytest


def tiny_sweep(store, *, L=(3,), seeds=(0, 1), steps=600, checkpoint_every=200, extra=None):
    """A sweep mapping of tiny runs (N = 27) that finishes in well under a second each."""
    data = {
        "name": "tiny",
        "store": str(store),
        "base": {
            "sim": {"v0": 0.1, "T": 5.0e-4, "J": 1.0},
            "run": {
                "steps": steps,
                "thermalize": 100,
                "sample_every": 100,
                "corr_every": 200,
                "checkpoint_every": checkpoint_every,
            },
        },
        "grid": {
            "law": [{"control": "linear", "g": 1.0e-2}, {"control": "marginal", "lam": 0.1}],
            "L": list(L),
            "seed": list(seeds),
        },
    }
    if extra:
        data.update(extra)
    return data


@pytest.fixture
def make_tiny():
    return tiny_sweep
