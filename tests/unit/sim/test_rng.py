import numpy as np
from scipy import stats

from flockenv.sim.rng import gaussian_block, noise_key


def test_gaussian_moments_and_independence():
    key = noise_key(np.random.SeedSequence(3))
    z = np.concatenate([gaussian_block(key, s, 20000) for s in range(10)])  # 200000 x 3
    m = z.size
    # Mean ~ N(0, 1/m), variance ~ N(1, 2/m), kurtosis of a normal is 3 (var of z^4 is 96).
    assert np.all(np.abs(z.mean(0)) < 5 * np.sqrt(3 / m))
    assert np.all(np.abs(z.var(0) - 1) < 5 * np.sqrt(3 * 2 / m))
    assert np.all(np.abs((z**4).mean(0) - 3) < 5 * np.sqrt(3 * 96 / m))
    # Components and consecutive steps uncorrelated: |r| < 5 / sqrt(n).
    c = np.corrcoef(z.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 5 / np.sqrt(len(z)))
    a, b = gaussian_block(key, 0, 50000), gaussian_block(key, 1, 50000)
    assert abs(np.corrcoef(a[:, 0], b[:, 0])[0, 1]) < 5 / np.sqrt(50000)
    # Distribution: Kolmogorov-Smirnov against N(0, 1).
    assert stats.kstest(z[:, 2], "norm").pvalue > 1e-4
    assert stats.kstest(z[:, 0], "norm").pvalue > 1e-4


def test_noise_is_a_function_of_the_counter():
    key = noise_key(np.random.SeedSequence(0))
    a = gaussian_block(key, 7, 100)
    assert np.array_equal(a, gaussian_block(key, 7, 100))
    assert not np.array_equal(a, gaussian_block(key, 8, 100))
    other = noise_key(np.random.SeedSequence(1))
    assert not np.array_equal(a, gaussian_block(other, 7, 100))


def test_gaussian_tails_have_the_normal_probabilities():
    # The ziggurat's rare branches: the tail beyond r = 3.4426 (base layer) and the
    # wedges. Counts of |z| > c over m draws are binomial: within 5 sd of m P(|z| > c).
    key = noise_key(np.random.SeedSequence(11))
    z = np.concatenate([gaussian_block(key, s, 200_000) for s in range(5)]).ravel()  # 3e6
    m = z.size
    for c in (0.5, 1.5, 2.5, 3.4426, 4.0, 4.5):
        p = 2 * stats.norm.sf(c)
        k = int(np.count_nonzero(np.abs(z) > c))
        assert abs(k - m * p) < 5 * np.sqrt(m * p * (1 - p)) + 1, c
    assert np.abs(z).max() > 4.5  # the tail branch is reached
    # The whole distribution: KS over all 3e6 draws, and each sign equally likely.
    assert stats.kstest(z, "norm").pvalue > 1e-4
    assert abs(np.count_nonzero(z > 0) - m / 2) < 5 * np.sqrt(m / 4)
