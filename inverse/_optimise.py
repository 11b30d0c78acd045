"""Multi-start gradient-based minimisation with optax (L-BFGS or Adam).

The starts run together, one iteration at a time: each running start's
iteration is one call of a jitted step, and the calls of one iteration run
in threads, one per running start, so that the starts share the cores (one
evaluation alone does not keep two busy; CHANGELOG). A Python loop around
them checks the stopping rule and drives a tqdm progress bar. The starts
are not batched with ``vmap``: L-BFGS's zoom line search is a
``while_loop``, and a batched ``while_loop`` runs every start for as many
trials as the slowest one needs (each trial a full simulation); with a large
body (three 2 700-step passes) it wedged the XLA CPU runtime of JAX 0.10
under XLA's default CPU options, and with the options importing vbijax sets
(YNNPACK fusions off) the vehicle-off benchmark took twice as long as mapped
one start after the other. The iterations stay in lockstep, so that which
start stops when (``prune`` compares them at one iteration) does not depend
on the threads' timing: a run gives the same answer every time. The final
objective values are those L-BFGS's line search computed at the final
points (Adam's are evaluated with ``vmap``). A start stops when its
objective decreased by less than ``tol`` over the last ``patience``
iterations (or went non-finite, when it is reset to its last finite point,
or, with ``Optimiser.prune``, when it cannot catch up with the best start at
its pace); from then on it is frozen and costs nothing. The step takes the
problem as an argument, so repeated identifications with the same shapes
reuse the compiled code, and so does a stage that runs fewer starts
(``active``) or holds some unknowns (a singular preconditioner).

Preconditioning: given a point ``x₀`` and a matrix ``C`` (P × P), the starts
are moved to whitened variables ``ξ`` with ``x = x₀ + C ξ``. With ``C =
H₀^(−1/2)`` from the Gauss–Newton Hessian at ``x₀`` the objective is close to
``½‖ξ‖²`` plus a linear term near ``x₀``: L-BFGS then starts with a well
scaled problem instead of one whose curvatures span many decades (damage
near a support vs at midspan, road elevations in mm, vehicle parameters).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Bool, Float, Int
from tqdm.auto import tqdm



@dataclasses.dataclass(frozen=True)
class Optimiser:
    """Optimiser settings.

    ``method``: ``"lbfgs"`` (optax.lbfgs with its zoom line search) or
    ``"adam"``. ``max_iter`` iterations at most; ``tol``: absolute decrease
    of the objective (units of ½χ²; a change of 0.5 moves one parameter
    combination by one standard deviation) over ``patience`` iterations
    below which a start stops. Looser is faster but can stop an
    ill-determined fit early: with 0.1, the benchmark's road-unknown case
    stopped after 52 iterations with an 11 % loss outside the zone, where
    0.01 reaches 0 %. ``learning_rate``: Adam's step size (in the
    free variables). ``memory_size``, ``max_linesearch_steps``: L-BFGS.
    ``prune``: with several starts, stop a start whose objective lies above
    the best start's by more than its own decrease over the last
    ``patience`` iterations, continued at that pace, could make up in the
    iterations left (it cannot win unless it speeds up); a stopped start
    costs nothing more. ``n_starts``: how many starts ``inverse.fit`` runs
    together (near-healthy, then single bumps spread over the span), each in
    a thread of its own: on the 2-core benchmark machine an iteration of
    three starts of the campaign's objective took about 1.8× one start's.
    """

    method: str = "lbfgs"
    max_iter: int = 150
    tol: float = 1e-2
    patience: int = 3
    learning_rate: float = 0.05
    memory_size: int = 10
    max_linesearch_steps: int = 15
    prune: bool = True
    n_starts: int = 3

    def __post_init__(self):
        if self.method not in ("lbfgs", "adam"):
            raise ValueError(f"optimiser.method: must be 'lbfgs' or 'adam', got {self.method!r}")
        for name, lo in (("max_iter", 1), ("patience", 1), ("memory_size", 1), ("max_linesearch_steps", 1),
                         ("n_starts", 1)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, int) or x < lo:
                raise ValueError(f"optimiser.{name}: must be an integer >= {lo}, got {x!r}")
        if not isinstance(self.prune, bool):
            raise ValueError(f"optimiser.prune: must be True or False, got {self.prune!r}")
        for name in ("tol", "learning_rate"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
                raise ValueError(f"optimiser.{name}: must be a finite number > 0, got {x!r}")

    def transformation(self):
        if self.method == "adam":
            return optax.adam(self.learning_rate)
        return optax.lbfgs(memory_size=self.memory_size,
                           linesearch=optax.scale_by_zoom_linesearch(self.max_linesearch_steps))


@partial(jax.jit, static_argnames=("fun", "settings"))
def _init(problem, params, *, fun, settings: Optimiser):
    """One start's optimiser state; for L-BFGS with the objective and its gradient at ``params``.

    L-BFGS reads the objective and gradient at its current point from its
    state, where the line search leaves them at each accepted point. They are
    evaluated here for the first iteration, so that the step holds no
    evaluation besides the line search's (``optax.value_and_grad_from_state``
    adds one more, behind a ``lax.cond``, which more than doubled the step's
    compile time).
    """
    state = settings.transformation().init(params)
    if settings.method == "lbfgs":
        value, grad = jax.value_and_grad(partial(fun, problem))(params)
        state = optax.tree_utils.tree_set(state, value=value, grad=grad)
    # optax's init leaves some counters weakly typed, while the update returns them strongly typed.
    return strongly_typed(state)


def strongly_typed(tree):
    """``tree`` with every leaf strongly typed: a loop that feeds a jitted step's outputs back as its
    inputs then calls it with one signature, where a weakly typed initial leaf would compile it twice."""
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=jnp.asarray(a).dtype), tree)


@partial(jax.jit, static_argnames=("fun", "settings"))
def _step(problem, params, state, *, fun, settings: Optimiser):
    """One iteration of one start: returns (params, state, objective at the input params)."""
    opt = settings.transformation()
    f = partial(fun, problem)
    if settings.method == "lbfgs":
        # At the point the last line search accepted, or the start's (``_init``).
        value, grad = optax.tree_utils.tree_get(state, "value"), optax.tree_utils.tree_get(state, "grad")
        updates, new_state = opt.update(grad, state, params, value=value, grad=grad, value_fn=f)
    else:
        value, grad = jax.value_and_grad(f)(params)
        updates, new_state = opt.update(grad, state, params)
    return optax.apply_updates(params, updates), new_state, value


def _concurrently(pool, fn, starts: list) -> dict:
    """``{j: fn(j)}`` for the starts ``starts``, each in a thread of ``pool``, every result computed
    (a jitted call returns before its computation ends: the thread waits for it, so that the calls
    overlap). JAX's settings that a ``with`` block sets hold in its own thread only: the caller's
    float64 setting, default device and matmul precision are set in each thread too, so that a
    start runs as it would in the caller's thread (in float64 under ``jax.enable_x64(True)``)."""
    x64, device = jax.config.jax_enable_x64, jax.config.jax_default_device
    precision = jax.config.jax_default_matmul_precision

    def run(j):
        with jax.enable_x64(x64), jax.default_device(device), jax.default_matmul_precision(precision):
            return j, jax.block_until_ready(fn(j))

    return dict(pool.map(run, starts))


@partial(jax.jit, static_argnames=("fun",))
def _values(problem, params, *, fun):
    return jax.vmap(partial(fun, problem))(params)


def layout(params: dict) -> tuple:
    """Static description ((key, shape), ...) of a dict of arrays, keys sorted."""
    return tuple((k, tuple(np.shape(params[k]))) for k in sorted(params))


def flatten(params: dict) -> Float[Array, " n_params"]:
    """Concatenate a dict of arrays (keys sorted) into one vector."""
    return jnp.concatenate([jnp.ravel(params[k]) for k in sorted(params)])


def unflatten(flat, lay: tuple) -> dict:
    out, i = {}, 0
    for k, shape in lay:
        size = int(np.prod(shape, dtype=int))
        out[k] = flat[i:i + size].reshape(shape)
        i += size
    return out


@partial(jax.tree_util.register_dataclass, data_fields=["problem", "origin", "transform"],
         meta_fields=["fun", "lay"])
@dataclasses.dataclass(frozen=True)
class Whitened:
    """``fun(problem, unflatten(origin + transform @ xi))`` as a problem of its own."""

    problem: object
    origin: object
    transform: object
    fun: object
    lay: tuple

    def params(self, xi) -> dict:
        return unflatten(self.origin + self.transform @ xi, self.lay)


def _whitened_objective(w: Whitened, xi):
    return w.fun(w.problem, w.params(xi))


@dataclasses.dataclass(frozen=True)
class Trace:
    """Outcome of ``minimise``: final ``params`` (leading axis = start),
    ``values`` (n_starts,), ``history`` (n_iter + 1, n_starts) objective per
    iteration (row 0 the start), ``iterations`` (n_starts,) used,
    ``converged`` (n_starts,) bool, ``pruned`` (n_starts,) bool: stopped
    by ``Optimiser.prune``."""

    params: dict[str, Float[Array, "n_starts ..."]]
    values: Float[np.ndarray, " n_starts"]
    history: Float[np.ndarray, "n_iter+1 n_starts"]
    iterations: Int[np.ndarray, " n_starts"]
    converged: Bool[np.ndarray, " n_starts"]
    pruned: Bool[np.ndarray, " n_starts"]


def minimise(fun, problem, params0: dict[str, Float[ArrayLike, "n_starts ..."]], settings: Optimiser, *,
             precondition: tuple[dict, Float[ArrayLike, "n_params n_params"]] | None = None,
             active: Bool[ArrayLike, " n_starts"] | None = None, progress: bool = True,
             desc: str = "identify") -> Trace:
    """Minimise ``fun(problem, params)`` from each start in ``params0`` (leading axis) in parallel.

    ``params`` is a dict of arrays. ``precondition``: optional ``(x0, C)``
    with ``x0`` a dict like one start and ``C`` (P, P) (module docstring); a
    singular ``C`` holds the combinations in its null space at ``x0`` (the
    starts are projected onto its range). ``active``: optional (n_starts,)
    bools; an inactive start is never evaluated and ends with objective
    ``inf`` (a stage can then run in the compiled step of a call with more
    starts).
    """
    n_starts = jax.tree_util.tree_leaves(params0)[0].shape[0]
    if precondition is not None:
        return _minimise_whitened(fun, problem, params0, settings, precondition, active, progress, desc)
    active = np.ones(n_starts, bool) if active is None else np.asarray(active, bool)
    if active.shape != (n_starts,) or not active.any():
        raise ValueError(f"active: must be {n_starts} bools with at least one True, got {active!r}")
    # Per start: its point, its last finite point and its optimiser state (none while inactive).
    params = [jax.tree_util.tree_map(lambda a, j=j: a[j], params0) for j in range(n_starts)]
    last_good = list(params)
    book = _Starts.begin(active)
    with ThreadPoolExecutor(max_workers=int(np.count_nonzero(active))) as pool:
        states = _concurrently(pool, lambda j: _init(problem, params[j], fun=fun, settings=settings),
                               np.flatnonzero(active).tolist())
        bar = tqdm(total=settings.max_iter, desc=desc, disable=not progress, leave=False)
        try:
            for it in range(settings.max_iter):
                stepped = _concurrently(pool, lambda j: _step(problem, params[j], states[j], fun=fun,
                                                              settings=settings),
                                        np.flatnonzero(~book.done).tolist())
                value = np.array(book.last(), dtype=float)  # a frozen start reports its last value
                for j, (_, _, v) in stepped.items():
                    value[j] = float(v)
                bad = book.record(it, value, settings)
                previous, last_good = last_good, list(params)
                for j, (p, s, _) in stepped.items():
                    # A non-finite objective: this start's point is unusable, return it to its
                    # last finite iterate (``record`` stopped it there).
                    params[j] = previous[j] if bad[j] else p
                    states[j] = s
                finite = value[np.isfinite(value)]
                bar.update(1)
                bar.set_postfix(objective=f"{finite.min():.6g}" if finite.size else "nan",
                                running=int(np.count_nonzero(~book.done)))
                if np.all(book.done):
                    break
        finally:
            bar.close()
    params, final = _final(fun, problem, params, states, last_good, book, settings)
    book.history.append(final)
    return Trace(params, final, np.asarray(book.history), book.iterations, book.converged, book.pruned)


def _minimise_whitened(fun, problem, params0, settings, precondition, active, progress, desc) -> Trace:
    """``minimise`` in the whitened variables ξ of ``precondition = (x0, C)``: x = x0 + C ξ."""
    x0, c = precondition
    lay = layout(x0)
    origin = flatten(x0)
    c = jnp.asarray(c)
    if c.shape != (origin.size, origin.size):
        raise ValueError(f"precondition: C must be ({origin.size}, {origin.size}), got {c.shape}")
    w = Whitened(problem, origin, c, fun, lay)
    starts = jax.vmap(flatten)(params0) - origin[None, :]
    xi0 = jnp.linalg.lstsq(c, starts.T)[0].T
    tr = minimise(_whitened_objective, w, xi0, settings, active=active, progress=progress, desc=desc)
    return dataclasses.replace(tr, params=jax.vmap(w.params)(tr.params))


@dataclasses.dataclass
class _Starts:
    """What ``minimise`` knows of each start between steps (host-side NumPy, (n_starts,) each)."""

    active: np.ndarray
    done: np.ndarray
    failed: np.ndarray
    failed_value: np.ndarray
    converged: np.ndarray
    pruned: np.ndarray
    iterations: np.ndarray
    history: list

    @classmethod
    def begin(cls, active):
        n = active.shape[0]
        return cls(active, ~active, np.zeros(n, bool), np.full(n, np.inf), np.zeros(n, bool), np.zeros(n, bool),
                   np.zeros(n, int), [])

    def last(self) -> np.ndarray:
        """The previous objective values (0 for active starts before the first step)."""
        return self.history[-1] if self.history else np.where(self.active, 0.0, np.inf)

    def record(self, it: int, value: np.ndarray, settings: Optimiser) -> np.ndarray:
        """Book step ``it``'s objective ``value`` (edited in place for failed starts); stops the starts
        that failed, converged (decrease below ``tol`` over ``patience`` steps) or cannot catch up
        (``prune``). Returns the starts that failed at this step."""
        bad = ~np.isfinite(value) & ~self.done
        if np.any(bad):
            self.failed_value[bad] = self.history[-1][bad] if self.history else np.inf
            self.failed |= bad
            self.done |= bad
        value[self.failed] = self.failed_value[self.failed]
        self.history.append(value)
        self.iterations[~self.done] = it + 1
        if it >= settings.patience:
            with np.errstate(invalid="ignore"):  # inactive starts: inf − inf
                decrease = self.history[-settings.patience - 1] - value
            newly = (~self.done) & (decrease < settings.tol)
            self.converged |= newly
            self.done |= newly
            if settings.prune and value.shape[0] > 1 and np.any(np.isfinite(value)):
                pace = np.maximum(decrease, 0.0) / settings.patience
                behind = value - np.min(value[np.isfinite(value)])
                hopeless = (~self.done) & (behind > pace * (settings.max_iter - it - 1))
                self.pruned |= hopeless
                self.done |= hopeless
        return bad


def _stack(trees: list):
    """One pytree with a leading start axis from per-start pytrees."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def _final(fun, problem, params: list, states: dict, last_good: list, book: _Starts, settings: Optimiser):
    """``(params, objective)`` at the end of ``minimise``, params stacked over the starts: inactive
    starts at ``inf``, failed ones at their last finite value, and a start whose last step diverged
    back at its previous point."""
    final = np.full(book.active.shape[0], np.inf)
    idx = np.flatnonzero(book.active)
    if settings.method == "lbfgs":
        # The zoom line search keeps the objective at its accepted point, i.e. at the
        # final params (a separate evaluation would compile one more program).
        final[idx] = [float(optax.tree_utils.tree_get(states[j], "value")) for j in idx]
    else:
        # The active starts only: an inactive start is never evaluated.
        final[idx] = np.asarray(_values(problem, _stack([params[j] for j in idx]), fun=fun))
    final[book.failed] = book.failed_value[book.failed]
    bad = ~np.isfinite(final) & book.active & ~book.failed
    # The last step of a start still running diverged: keep its previous point.
    params = [last_good[j] if bad[j] else p for j, p in enumerate(params)]
    final[bad] = book.history[-1][bad]
    return _stack(params), final
