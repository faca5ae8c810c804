import numpy as np
import pytest

from uwcalib.core.errors import InputError
from uwcalib.calib.search_space import SearchSpace, check_bounds, preset_bounds

START = np.array([1000.0, 990.0, 640.0, 360.0, -0.2, 0.1, 0.0, 0.001, -0.001])


def test_presets():
    lb, ub = preset_bounds("tight", START, (1280, 720))
    np.testing.assert_allclose(ub - START, [100, 99, 64, 36, 1, 1, 1, 0.05, 0.05])
    np.testing.assert_allclose(START - lb, ub - START)
    lb, ub = preset_bounds("paper", START, (1280, 720))
    np.testing.assert_allclose(ub - START, [500, 500, 100, 100, 50, 50, 50, 10, 10])
    with pytest.raises(InputError):
        preset_bounds("wide", START, (1280, 720))


def test_bad_bounds():
    lb, ub = preset_bounds("tight", START, (1280, 720))
    with pytest.raises(InputError, match="lb >= ub for fy"):
        check_bounds(lb, np.where(np.arange(9) == 1, lb[1], ub))
    with pytest.raises(InputError, match="9 values"):
        check_bounds(lb[:8], ub[:8])


@pytest.mark.parametrize("coordinates", ["raw", "unit", "centred"])
def test_round_trip_and_box(coordinates):
    lb, ub = START - [10, 20, 5, 5, 1, 1, 1, 0.1, 0.1], START + [30, 20, 5, 15, 1, 2, 1, 0.1, 0.3]
    space = SearchSpace(lb, ub, START, coordinates)
    X = np.random.default_rng(0).uniform(lb, ub, (50, 9))
    np.testing.assert_allclose(space.to_physical(space.to_search(X)), X, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(space.to_physical(space.search_lb), lb)
    np.testing.assert_allclose(space.to_physical(space.search_ub), ub)


def test_centred_puts_the_start_at_zero():
    lb, ub = START - 1, START + [3] * 9
    space = SearchSpace(lb, ub, START, "centred")
    np.testing.assert_allclose(space.to_search(START), 0, atol=1e-15)
    np.testing.assert_allclose(space.to_physical(np.zeros(9)), START)
