"""Stages 2–4 of an identification: calibrate the nuisance unknowns, fit, refit the zones.

Each stage is one call of ``inverse.minimise`` on ``inverse.objective``
(½χ² + penalties), all starts together, and returns a ``Fit``. The stages
share one compiled step: they run the same number of starts (a stage that
needs fewer runs the others inactive), the same shapes, and hold unknowns
through the preconditioner instead of changing the parameter layout.

Preconditioning: ``x = x₀ + C ξ`` with ``C = H₀^(−1/2)`` from the
Gauss–Newton Hessian at the near-healthy start ``x₀`` (in the free
variables), so that L-BFGS starts on a well-scaled problem
(``inverse._optimise``).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ._loss import Problem, objective
from ._optimise import Optimiser, Trace, flatten, minimise
from ._decision import check_threshold
from ._problem import checked
from ._result import find_zones
from ._uncertainty import gauss_newton, inverse_sqrt

#: Elements added on each side of a found zone before its refit (the sparse fit tends to
#: concentrate a zone's loss on its core).
REFIT_MARGIN = 2
#: The refit releases elements whose sparse-fit loss exceeds this fraction of the zone
#: threshold: the sparsity prior can shrink a real zone's loss below the threshold (near a
#: support, where the data say little), and a zone left shrunk keeps the prior's narrow
#: intervals around a wrong, near-healthy estimate.
RELEASE_FRACTION = 0.5
#: Loss (1 − f) of the near-healthy start: at exactly zero loss the softplus map of the
#: factors is flat and the first gradient would barely move the damage.
START_LOSS = 0.01


@dataclasses.dataclass(frozen=True)
class Fit:
    """The outcome of one stage: every start's ``trace`` and the best one.

    ``stage``: ``"calibration"``, ``"fit"`` or ``"refit"``; ``trace``: the
    ``inverse.minimise`` trace of all starts; ``best``: index of the start
    with the lowest finite objective; ``optimiser`` the settings it ran with;
    ``precondition``: the ``(x₀, C)`` it ran with; ``previous``: the fit a
    refit went on from (its iterations and history come first).
    """

    stage: str
    trace: Trace
    best: int
    optimiser: Optimiser
    precondition: tuple[dict[str, Float[Array, "..."]], Float[ArrayLike, "n_params n_params"]]
    previous: Fit | None = None

    @property
    def free(self) -> dict[str, Float[Array, "..."]]:
        """The best start's free variables (``Problem.natural_from_free`` gives the natural ones)."""
        return jax.tree_util.tree_map(lambda a: a[self.best], self.trace.params)

    @property
    def value(self) -> float:
        """Objective (½χ² + penalties) at the best start's final point."""
        return float(self.trace.values[self.best])

    @property
    def converged(self) -> bool:
        return bool(self.trace.converged[self.best])

    @property
    def iterations(self) -> int:
        """Iterations of the best start in this stage alone."""
        return int(self.trace.iterations[self.best])

    # A refit's start j goes on from the fit's start j: the chain follows one index.
    def _iterations_of(self, start: int) -> int:
        before = self.previous._iterations_of(start) if self.previous is not None else 0
        return before + int(self.trace.iterations[start])

    def _history_of(self, start: int) -> np.ndarray:
        own = np.asarray(self.trace.history[:, start])
        return own if self.previous is None else np.concatenate([self.previous._history_of(start), own[1:]])

    @property
    def n_iterations(self) -> int:
        """Iterations of the best start, those of the fit a refit went on from included."""
        return self._iterations_of(self.best)

    @property
    def history(self) -> Float[np.ndarray, " n_iter+1"]:
        """(n_iter + 1,) objective of the best start per iteration, a refit's after its fit's."""
        return self._history_of(self.best)

    def chain(self) -> list:
        """This fit and the ones it went on from, first first."""
        return ([] if self.previous is None else self.previous.chain()) + [self]


def _best_start(trace: Trace) -> int:
    """Index of the start with the lowest finite final objective."""
    return int(np.argmin(np.where(np.isfinite(trace.values), trace.values, np.inf)))


def _check(problem, optimiser) -> Optimiser:
    if not isinstance(problem, Problem):
        raise ValueError(f"problem: must be an inverse.Problem (from inverse.build_problem), got "
                         f"{type(problem).__name__}")
    return checked("optimiser", optimiser, Optimiser, Optimiser())


def nuisance_start(problem: Problem) -> dict[str, Float[Array, "..."]]:
    """Free variables of the nominal vehicle and road unknowns (all zero: the priors' means); ``{}`` without."""
    out = {}
    if problem.vehicle_estimate is not None:
        out["vehicle"] = jnp.zeros((len(problem.vehicles), len(problem.vehicle_estimate.names)))
    if problem.road_estimate is not None:
        out["road"] = jnp.zeros(np.asarray(problem.road_stations).size)
    return out


def _stacked(params: dict, n: int) -> dict:
    return {k: jnp.stack([v] * n) for k, v in params.items()}


def calibrate(problem: Problem, optimiser: Optimiser | None = None, *, progress: bool = True) -> Fit:
    """Fit the vehicle and road unknowns alone, with the bridge held healthy.

    Started jointly from the nominal vehicle, the damage field absorbs the
    vehicle's error first (every element softens to mimic a softer
    suspension) and L-BFGS stalls in that local minimum; a calibrated
    vehicle leaves only the damage to explain. The damage is held by a
    preconditioner that is zero on it. Raises when the problem has no
    vehicle or road unknowns.
    """
    optimiser = _check(problem, optimiser)
    nuisance = nuisance_start(problem)
    if not nuisance:
        raise ValueError("problem: has no vehicle or road unknowns to calibrate (vehicle_estimate and a "
                         "RoadEstimate are both absent)")
    x_cal = {"damage": problem.basis.initial(START_LOSS), **nuisance}
    h_nat, slices, _, _, _ = gauss_newton(problem, problem.natural_from_free(x_cal))
    n_damage = slices["damage"].stop  # "damage" sorts first among the keys
    c = np.zeros_like(h_nat)
    c[n_damage:, n_damage:] = inverse_sqrt(h_nat[n_damage:, n_damage:])
    n = optimiser.n_starts
    # Run as the first of the fit's starts (the others inactive): the fit's compiled step.
    trace = minimise(objective, problem, _stacked(x_cal, n), optimiser, precondition=(x_cal, c),
                     active=[True] + [False] * (n - 1), progress=progress, desc="calibrate")
    return Fit("calibration", trace, 0, optimiser, (x_cal, c))


def _starts(problem: Problem, n_starts: int, nuisance: dict) -> dict:
    """Near-healthy first, then single bumps spread evenly over the basis."""
    basis = problem.basis
    bumps = [None] + [int(round((j - 0.5) * basis.n_basis / (n_starts - 1))) for j in range(1, n_starts)]
    damage = jnp.stack([basis.initial(START_LOSS, bump=b) for b in bumps])
    return {"damage": damage, **_stacked(nuisance, n_starts)}


def fit(problem: Problem, optimiser: Optimiser | None = None, *, start: Fit | None = None,
        progress: bool = True) -> Fit:
    """Minimise ``inverse.objective`` from ``optimiser.n_starts`` starts at once; the best one wins.

    The starts: near-healthy, then single bumps spread over the span; the
    vehicle and road unknowns start at ``start``'s (a ``calibrate`` result)
    or at their nominal values. Preconditioned with the Gauss–Newton
    Hessian at the near-healthy start (module docstring).
    """
    optimiser = _check(problem, optimiser)
    nuisance = nuisance_start(problem)
    if start is not None:
        nuisance = {k: v for k, v in start.free.items() if k != "damage"}
    params0 = _starts(problem, optimiser.n_starts, nuisance)
    x_ref = jax.tree_util.tree_map(lambda a: a[0], params0)
    h_nat, _, _, _, _ = gauss_newton(problem, problem.natural_from_free(x_ref))
    d = np.asarray(flatten(problem.natural_slope(x_ref)))
    c = inverse_sqrt(d[:, None] * h_nat * d[None, :])  # the natural → free map is diagonal
    trace = minimise(objective, problem, params0, optimiser, precondition=(x_ref, c), progress=progress)
    return Fit("fit", trace, _best_start(trace), optimiser, (x_ref, c))


def released_elements(problem: Problem, free: dict, threshold: float) -> Bool[np.ndarray, " n_elements"] | None:
    """(n_elements,) bool: the elements a refit releases from the sparsity weight.

    Those whose loss at ``free`` exceeds ``RELEASE_FRACTION`` × ``threshold``
    (the zone threshold), each run widened by ``REFIT_MARGIN`` elements along
    its line. ``None`` when the regularisation has no sparsity weight or no
    element's loss exceeds that: there is nothing to refit.
    """
    if problem.sparsity is None or not np.any(np.asarray(problem.sparsity) > 0):
        return None
    lines = np.asarray(problem.factors(problem.natural_from_free(free))).reshape(problem.n_lines, -1)
    n = lines.shape[1]
    out = np.zeros(lines.shape, bool)  # zones along each line (a grillage's girders)
    for row, factors in zip(out, lines):
        # On a unit element length the zones' ends are element indices.
        for a, b, _ in find_zones(factors, float(n), RELEASE_FRACTION * threshold):
            row[max(round(a) - REFIT_MARGIN, 0): min(round(b) + REFIT_MARGIN, n)] = True
    return out.ravel() if out.any() else None


def refit_zones(problem: Problem, result: Fit, threshold: float = 0.05, *,
                progress: bool = True) -> tuple[Problem, Fit]:
    """Refit with the sparsity weight lifted on the zones ``result`` found: ``(problem, fit)``.

    The sparse fit locates the zones (losses above ``RELEASE_FRACTION`` ×
    ``threshold``, each widened by ``REFIT_MARGIN`` elements: a zone the
    prior shrank below the threshold is sized too); the refit sizes their losses
    from the data without the prior's shrinkage, a relaxed two-stage
    estimate; the weight stays elsewhere. Every start goes on from its
    optimum, so the refit runs the same compiled step. Returns the problem
    with the new weights and the refit, or ``(problem, result)`` unchanged
    when there is nothing to refit. Where the refit starts, the objective
    may step up once: released elements start again from a 1 % loss.
    """
    check_threshold(threshold)
    released = released_elements(problem, result.free, threshold)
    if released is None:
        return problem, result
    weights = np.asarray(problem.sparsity).copy()
    weights[released] = 0.0
    problem = dataclasses.replace(problem, sparsity=jnp.asarray(weights))
    restart = result.trace.params
    if problem.basis.kind == "elements":
        # Released elements at ~zero loss sit where the softplus is flat: lift them to
        # the start loss, so that the zone can widen if the data want it.
        z0 = problem.basis.initial(START_LOSS)
        restart = {**restart, "damage": jnp.where(jnp.asarray(released), jnp.maximum(restart["damage"], z0),
                                                  restart["damage"])}
    trace = minimise(objective, problem, restart, result.optimiser, precondition=result.precondition,
                     progress=progress, desc="refit")
    return problem, Fit("refit", trace, _best_start(trace), result.optimiser, result.precondition, previous=result)
