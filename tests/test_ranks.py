"""metrics.ranks.average_ranks against scipy.stats.rankdata (method "average")."""
import numpy as np
import pytest
from scipy.stats import rankdata

from confbench.metrics.ranks import average_ranks


@pytest.mark.parametrize("n", [0, 1, 2, 7, 1000])
@pytest.mark.parametrize("kind", ["float32", "float64 with ties", "int with ties", "constant"])
def test_average_ranks_equal_scipy(n, kind):
    rng = np.random.default_rng(n)
    a = {"float32": lambda: rng.normal(size=n).astype(np.float32),
         "float64 with ties": lambda: np.round(rng.normal(size=n), 1),
         "int with ties": lambda: rng.integers(0, 4, size=(n,)),
         "constant": lambda: np.full(n, 3.0)}[kind]()
    got = average_ranks(a)
    assert got.dtype == np.float64 and got.shape == (n,)
    assert np.array_equal(got, rankdata(a, method="average"))


def test_two_dimensional_input_is_ranked_flat():
    a = np.array([[3.0, 1.0], [1.0, 2.0]])
    assert average_ranks(a).tolist() == [4.0, 1.5, 1.5, 3.0]
