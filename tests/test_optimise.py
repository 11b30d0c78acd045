"""inverse._optimise: the multi-start optimiser (pruning, frozen and inactive starts, preconditioning)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inverse


def _bowl(centre, params):
    return jnp.sum((params["x"] - centre) ** 2)


def _bowl_counted(centre, params):
    jax.debug.callback(_EVALUATIONS.append, params["x"])
    return _bowl(centre, params)


_EVALUATIONS = []


def test_hopeless_start_is_pruned_and_the_best_start_runs_on():
    # Adam at a small rate moves each start by ~0.05 per iteration: the far start gains
    # ~1.3 per iteration while ~170 behind, and cannot catch up in the 15 iterations.
    params0 = {"x": jnp.asarray([[2.0], [-10.0]])}
    adam = inverse.Optimiser("adam", max_iter=15, learning_rate=0.05, tol=1e-12)
    trace = inverse.minimise(_bowl, jnp.asarray(3.0), params0, adam, progress=False)
    assert trace.pruned.tolist() == [False, True]
    assert trace.iterations[1] < 8 and trace.iterations[0] == 15
    k = int(trace.iterations[1])
    # Frozen from the iteration it was pruned: its point and reported objective stay put.
    np.testing.assert_array_equal(trace.history[k + 1:-1, 1], trace.history[k, 1])
    kept = inverse.minimise(_bowl, jnp.asarray(3.0), params0, dataclasses.replace(adam, prune=False),
                            progress=False)
    assert not kept.pruned.any() and kept.iterations.tolist() == [15, 15]
    # The surviving start follows exactly the path it follows without pruning.
    np.testing.assert_array_equal(np.asarray(trace.params["x"][0]), np.asarray(kept.params["x"][0]))


def test_frozen_start_is_not_evaluated():
    _EVALUATIONS.clear()
    params0 = {"x": jnp.asarray([[3.0], [0.0]])}  # the first start is at its minimum: it stops at once
    adam = inverse.Optimiser("adam", max_iter=12, learning_rate=0.5, tol=1e-6, patience=1, prune=False)
    trace = inverse.minimise(_bowl_counted, jnp.asarray(3.0), params0, adam, progress=False)
    jax.effects_barrier()
    assert trace.converged[0] and trace.iterations[0] <= 2
    # Every iteration evaluates the running starts only (plus the two final evaluations of both).
    assert len(_EVALUATIONS) == int(trace.iterations.sum()) + 2


@pytest.mark.slow
def test_inactive_starts_are_never_evaluated_and_the_active_one_runs_as_if_alone():
    _EVALUATIONS.clear()
    centre = jnp.asarray([3.0, -2.0])
    params0 = {"x": jnp.asarray([[0.5, 0.5], [7.0, 7.0], [8.0, 8.0]])}
    lbfgs = inverse.Optimiser("lbfgs", max_iter=20, tol=1e-12)
    trace = inverse.minimise(_bowl_counted, centre, params0, lbfgs, active=[True, False, False], progress=False)
    jax.effects_barrier()
    seen = np.asarray(_EVALUATIONS).reshape(-1, 2)
    assert seen.size and not np.any(seen >= 7.0)  # no evaluation at (or from) the inactive starts
    assert trace.iterations[1:].tolist() == [0, 0] and np.all(np.isinf(trace.values[1:]))
    np.testing.assert_array_equal(np.asarray(trace.params["x"][1:]), np.asarray(params0["x"][1:]))
    alone = inverse.minimise(_bowl, centre, {"x": params0["x"][:1]}, lbfgs, progress=False)
    np.testing.assert_allclose(np.asarray(trace.params["x"][0]), np.asarray(alone.params["x"][0]), rtol=1e-12)
    # L-BFGS's final objective is the line search's value at the final point.
    assert trace.values[0] == pytest.approx(float(_bowl(centre, {"x": trace.params["x"][0]})), rel=1e-12, abs=1e-300)
    # Adam's final objective is evaluated for the active start alone.
    _EVALUATIONS.clear()
    adam = inverse.Optimiser("adam", max_iter=5, learning_rate=0.1, tol=1e-12)
    trace = inverse.minimise(_bowl_counted, centre, params0, adam, active=[True, False, False], progress=False)
    jax.effects_barrier()
    seen = np.asarray(_EVALUATIONS).reshape(-1, 2)
    assert len(seen) == 6 and not np.any(seen >= 7.0) and np.all(np.isinf(trace.values[1:]))
    assert trace.values[0] == pytest.approx(float(_bowl(centre, {"x": trace.params["x"][0]})), rel=1e-12)
    with pytest.raises(ValueError, match="active"):
        inverse.minimise(_bowl, centre, params0, lbfgs, active=[False, False, False], progress=False)
    with pytest.raises(ValueError, match="active"):
        inverse.minimise(_bowl, centre, params0, lbfgs, active=[True], progress=False)


def _rosenbrock(scale, params):
    x = params["x"]
    return jnp.sum(scale * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2)


def test_starts_stepped_in_threads_follow_exactly_the_paths_they_follow_alone():
    # The starts' iterations run concurrently in threads: each start's path, objective history and
    # stopping point must be those of the same start run on its own (no state shared between threads).
    params0 = {"x": jnp.asarray([[-1.2, 1.0, 0.5], [0.0, 0.0, 0.0], [2.0, -1.5, 1.0]])}
    lbfgs = inverse.Optimiser("lbfgs", max_iter=40, tol=1e-10, prune=False)
    together = inverse.minimise(_rosenbrock, jnp.asarray(10.0), params0, lbfgs, progress=False)
    assert together.iterations.min() > 5  # every start took steps of its own
    for j in range(3):
        alone = inverse.minimise(_rosenbrock, jnp.asarray(10.0), {"x": params0["x"][j:j + 1]}, lbfgs,
                                 progress=False)
        n = int(alone.iterations[0])
        assert together.iterations[j] == n and together.converged[j] == alone.converged[0]
        np.testing.assert_array_equal(np.asarray(together.params["x"][j]), np.asarray(alone.params["x"][0]))
        np.testing.assert_array_equal(together.history[:n, j], alone.history[:n, 0])
        assert together.values[j] == alone.values[0]


_TRACED_FLOAT = []


def _rosenbrock_noting_precision(scale, params):
    _TRACED_FLOAT.append(jnp.result_type(float))  # at trace time, in the thread that traces
    return _rosenbrock(scale, params)


def test_the_starts_threads_run_under_the_callers_precision():
    # A `with jax.enable_x64(...)` block holds in its own thread only: the starts' threads must
    # trace and run as the caller's does (here float32 inside a float64 process).
    _TRACED_FLOAT.clear()
    lbfgs = inverse.Optimiser("lbfgs", max_iter=5, prune=False)
    with jax.enable_x64(False):
        params0 = {"x": jnp.asarray([[-1.2, 1.0], [0.0, 0.0]])}
        trace = inverse.minimise(_rosenbrock_noting_precision, jnp.asarray(10.0), params0, lbfgs, progress=False)
    assert _TRACED_FLOAT and set(_TRACED_FLOAT) == {np.dtype("float32")}
    assert trace.params["x"].dtype == jnp.float32
    assert jnp.asarray(1.0).dtype == jnp.float64  # the process's own setting is untouched


def test_a_singular_preconditioner_holds_its_null_space():
    # x = x0 + C ξ with C = diag(1, 0): the second coordinate stays at x0 while the first is fitted.
    centre = jnp.asarray([3.0, -2.0])
    x0 = {"x": jnp.asarray([0.0, 0.5])}
    c = np.diag([1.0, 0.0])
    trace = inverse.minimise(_bowl, centre, {"x": jnp.asarray([[0.0, 0.5]])}, inverse.Optimiser(max_iter=20),
                             precondition=(x0, c), progress=False)
    np.testing.assert_allclose(np.asarray(trace.params["x"][0]), [3.0, 0.5], atol=1e-8)


def test_optimiser_prune_must_be_bool():
    with pytest.raises(ValueError, match="optimiser.prune"):
        inverse.Optimiser(prune="yes")
