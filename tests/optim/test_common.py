"""The contract every optimiser keeps (shared abstract test class), and what each one reaches on
small shifted test functions within a stated budget."""

import numpy as np
import pytest

from uwcalib import optim
from uwcalib.core.errors import InputError

D = 10
SHIFT = np.random.default_rng(123).uniform(-0.8, 0.8, D)  # optimum away from the origin


def shifted_sphere(X):
    """Optimum 0 at 100·SHIFT, box ±100."""
    return ((X - 100 * SHIFT) ** 2).sum(axis=1)


def shifted_rastrigin(X):
    """Optimum 0 at 5.12·SHIFT, box ±5.12."""
    Z = X - 5.12 * SHIFT
    return 10 * D + (Z * Z - 10 * np.cos(2 * np.pi * Z)).sum(axis=1)


def sphere(X):
    return (X**2).sum(axis=1)


class CountingObjective:
    def __init__(self, f):
        self.f, self.calls, self.seen = f, 0, 0

    def __call__(self, X):
        assert X.ndim == 2 and X.shape[1] == D
        self.calls += 1
        self.seen += X.shape[0]
        return self.f(X)


BOX = (-100 * np.ones(D), 100 * np.ones(D))


class OptimizerContract:
    """Subclasses set ``name``; every test here runs for each registered algorithm."""

    name: str

    def run(self, **kw):
        f = kw.pop("f", shifted_sphere)
        kw.setdefault("iterations", 40)
        kw.setdefault("seed", 0)
        return optim.minimize(self.name, f, *BOX, **kw)

    def test_result_shapes_and_bounds(self):
        seen = []

        def spy(X):
            seen.append(X.copy())
            return shifted_sphere(X)

        res = self.run(f=spy, iterations=30, population=12)
        assert res.x.shape == (D,) and np.isfinite(res.fun)
        assert res.nit == 30 and res.history.shape == (30,) and res.history_nfev.shape == (30,)
        assert res.algorithm == self.name and res.seed == 0 and res.stop_reason == "iterations"
        everything = np.concatenate(seen)
        assert np.all(everything >= BOX[0]) and np.all(everything <= BOX[1])
        assert res.fun == pytest.approx(shifted_sphere(res.x[None])[0], rel=0, abs=0)
        assert res.fun == shifted_sphere(everything).min()  # best of everything scored

    def test_history_monotone_and_ends_at_fun(self):
        res = self.run(iterations=50)
        assert np.all(np.diff(res.history) <= 0)
        assert res.history[-1] == res.fun

    def test_nfev_counts_every_candidate_and_respects_the_budget(self):
        f = CountingObjective(shifted_sphere)
        res = optim.minimize(self.name, f, *BOX, iterations=25, population=10, seed=1)
        solver = optim.make(self.name)
        assert res.nfev == f.seen
        assert res.nfev <= 25 * solver.evaluations_per_iteration(10)
        assert res.history_nfev[-1] == res.nfev and np.all(np.diff(res.history_nfev) > 0)

        f = CountingObjective(shifted_sphere)
        per = solver.evaluations_per_iteration(10)
        res = optim.minimize(self.name, f, *BOX, max_evaluations=1000, population=10, seed=1)
        assert res.nfev == f.seen <= 1000
        assert res.nit == 1000 // per and res.stop_reason == "max_evaluations"

        res = optim.minimize(self.name, shifted_sphere, *BOX, iterations=5, max_evaluations=10**6, population=10)
        assert res.nit == 5 and res.stop_reason == "iterations"

    def test_same_seed_identical_bit_for_bit(self):
        a, b = self.run(seed=42), self.run(seed=42)
        np.testing.assert_array_equal(a.history, b.history)
        np.testing.assert_array_equal(a.x, b.x)
        assert a.nfev == b.nfev

    def test_different_seeds_differ(self):
        a, b = self.run(seed=1), self.run(seed=2)
        assert not np.array_equal(a.history, b.history)

    def test_callback_can_stop(self):
        states = []

        def stop_at_7(state):
            states.append(state)
            return state.nit == 7

        res = self.run(iterations=50, callback=stop_at_7)
        assert res.nit == 7 and res.stop_reason == "callback" and len(states) == 7
        assert states[-1].best_f == res.fun and states[-1].nfev == res.nfev

    def test_start_point_is_in_the_first_population(self):
        start = 100 * SHIFT  # the optimum itself
        res = self.run(iterations=3, x0=start)
        assert res.fun == 0.0

    def test_bad_budget_is_input_error(self):
        with pytest.raises(InputError):
            optim.minimize(self.name, sphere, *BOX)
        with pytest.raises(InputError):
            optim.minimize(self.name, sphere, *BOX, iterations=0)
        with pytest.raises(InputError):
            optim.minimize(self.name, sphere, BOX[1], BOX[0], iterations=3)


class TestSMA(OptimizerContract):
    name = "sma"


class TestORSMA(OptimizerContract):
    name = "orsma"


class TestSMAWithONP(OptimizerContract):
    name = "sma+onp"


class TestSMAWithOBL(OptimizerContract):
    name = "sma+obl"


class TestSOA(OptimizerContract):
    name = "soa"


class TestSOACode(OptimizerContract):
    name = "soa-code"


class TestPSO(OptimizerContract):
    name = "pso"


class TestPSOLDW(OptimizerContract):
    name = "pso-ldw"


def test_every_registered_algorithm_is_tested():
    tested = {cls.name for cls in OptimizerContract.__subclasses__()}
    assert tested == set(optim.ALGORITHMS)


# --- what each algorithm reaches: 10-D, population 30, 300 iterations, median of 3 seeds -------------
# Tolerances from measurement (benchmarks/bench_functions.py prints the full tables): about 10x
# above what was measured, so they catch a broken algorithm, not noise.

def median_fun(name, f, half_width, iterations=300):
    box = (-half_width * np.ones(D), half_width * np.ones(D))
    return float(np.median([optim.minimize(name, f, *box, iterations=iterations, seed=s).fun for s in range(3)]))


def random_search_best(f, half_width, n):
    X = np.random.default_rng(0).uniform(-half_width, half_width, (n, D))
    return float(f(X).min())


@pytest.mark.parametrize("name, sphere_tol, rastrigin_tol", [
    ("sma", 0.5, 30.0), ("orsma", 0.5, 30.0), ("sma+onp", 0.5, 30.0), ("sma+obl", 0.5, 30.0),
    ("pso", 1e-6, 40.0), ("pso-ldw", 1e-2, 30.0),
])
def test_reaches_tolerance_on_shifted_functions(name, sphere_tol, rastrigin_tol):
    assert median_fun(name, shifted_sphere, 100) < sphere_tol
    assert median_fun(name, shifted_rastrigin, 5.12) < rastrigin_tol


def test_soa_code_beats_random_search_on_shifted_functions():
    budget = 300 * 30
    assert median_fun("soa-code", shifted_sphere, 100) < 0.5 * random_search_best(shifted_sphere, 100, budget)
    assert median_fun("soa-code", shifted_rastrigin, 5.12) < 0.8 * random_search_best(shifted_rastrigin, 5.12, budget)


def test_soa_solves_the_centred_sphere_but_not_the_shifted_one():
    """The 2019 equations converge toward the origin and the box edges (|x·y·z| up to ~1e8): on the
    unshifted sphere SOA does far better than random search, on the shifted one it does worse.
    This is a property of the published equations, recorded here so a change to it is noticed."""
    budget = 300 * 30
    assert median_fun("soa", sphere, 100) < 0.1 * random_search_best(sphere, 100, budget)
    assert median_fun("soa", shifted_sphere, 100) > random_search_best(shifted_sphere, 100, budget)


def test_sma_degenerate_population_has_no_nan():
    """All individuals equal fitness (a flat objective): the weights' 0/0 is guarded."""
    res = optim.minimize("sma", lambda X: np.ones(X.shape[0]), *BOX, iterations=20, seed=0)
    assert res.fun == 1.0 and np.all(np.isfinite(res.x))


def test_sma_sequential_update_is_available_and_close():
    seq = optim.minimize("sma", shifted_sphere, *BOX, iterations=200, seed=0, options={"update": "sequential"})
    assert seq.fun < 1.0
