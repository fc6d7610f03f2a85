"""bellmanrl.stats: the one t interval of curves and the one moving average, by hand."""

import numpy as np
import pytest

from bellmanrl.errors import ConfigError
from bellmanrl.stats import mean_band, moving_average, t_half_width, t_interval

T4 = 2.7764451051977987  # t_{4, 0.975} from a printed table


def test_t_half_width_by_hand_and_per_column():
    assert t_half_width([1.0, 2.0, 3.0, 4.0, 5.0]) == pytest.approx(T4 * np.sqrt(0.5), rel=1e-12)
    cols = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0], [5.0, 0.0]])
    np.testing.assert_allclose(t_half_width(cols), [T4 * np.sqrt(0.5), 0.0], rtol=1e-12)
    assert t_half_width([3.0]) == np.inf
    assert t_interval([1.0, 2.0, 3.0, 4.0, 5.0]).half_width == pytest.approx(t_half_width([1, 2, 3, 4, 5]))


def test_mean_band_is_clipped_to_the_possible_range():
    m, lo, hi = mean_band(np.array([[0.0, 1.0], [1.0, 1.0]]))
    np.testing.assert_allclose(m, [0.5, 1.0])
    assert lo[0] < -5 and hi[0] > 5  # t_1 = 12.7: two seeds say little
    _, lo, hi = mean_band(np.array([[0.0, 1.0], [1.0, 1.0]]), lower=0.0, upper=1.0)
    np.testing.assert_allclose(lo, [0.0, 1.0])
    np.testing.assert_allclose(hi, [1.0, 1.0])
    m, lo, hi = mean_band(np.array([0.2, 0.4]))  # one run: no interval
    np.testing.assert_allclose([m, lo, hi], [[0.2, 0.4]] * 3)


def test_moving_average_valid_and_trailing_by_hand():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(moving_average(x, 2), [1.5, 2.5, 3.5])
    np.testing.assert_allclose(moving_average(x, 2, mode="trailing"), [1.0, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(moving_average(x, 3, mode="trailing"), [1.0, 1.5, 2.0, 3.0])
    np.testing.assert_allclose(moving_average(np.stack([x, 2 * x]), 2), [[1.5, 2.5, 3.5], [3.0, 5.0, 7.0]])
    np.testing.assert_array_equal(moving_average(x, 5), x)  # a window longer than the curve: unchanged
    np.testing.assert_array_equal(moving_average(x, 1), x)
    with pytest.raises(ConfigError, match="smoothing mode"):
        moving_average(x, 2, mode="centered")
