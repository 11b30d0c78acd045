"""The full posterior of an identification by NUTS (blackjax), preconditioned by its Laplace approximation.

The Laplace interval (``inverse._uncertainty``) is local: it is centred on
the optimum, ignores the bound ``loss ≥ 0`` and cannot see a posterior that
is far from Gaussian, such as the width–severity trade-off of a zone when
the road is unknown. ``sample_posterior`` draws from the posterior
itself with the No-U-Turn Sampler (Hoffman & Gelman 2014) of blackjax, an
optional dependency (``pip install "vbijax[sampling]"``).

Target density, in the optimiser's free variables ``x`` (damage ``z``,
whitened road and vehicle variables):

    log p(x) = −(½χ²(x) + R(x)) + Σ_k [log σ(z_k/s) + log sech²(u_k/c)],

the objective of ``inverse.identify`` plus the log-Jacobian of
``z → w = c·tanh(u/c)`` with ``u = s·softplus(z/s)`` (``c = 1 − f_min``, ``s``
the basis' sharpness): the priors are densities with respect to the
saturated weights ``w`` in [0, c), which for the per-element basis are the
element losses themselves. (Without that term the density in ``z`` would
be flat where the softplus is: improper.) The noise levels are those behind
the Laplace intervals (re-estimated from the residuals where they were not
given), and the priors those of the final fit (the refit's sparsity
weights).

The chains sample the damage weights through a softplus of their own,
``u = t·softplus(y/t)``, with ``t`` each weight's Laplace standard deviation
(the density is the same; only the coordinates change): with the
optimiser's sharp softplus (``s`` = 0.01) the density of an undamaged
element, whose posterior piles up at ``u = 0``, falls off like ``e^(z/s)``
below zero, a wall far steeper than the posterior's width that forces tiny
steps; with ``t`` it falls off on the posterior's own scale. They run in
whitened variables ``ξ``, ``x = x̂ + L ξ`` with ``L Lᵀ`` the Laplace
covariance, which takes the kinked priors (total variation, sparsity) near
their kinks by their own variances (``inverse._uncertainty.kink_curvature``; the
damage block taken in ``y`` as in ``u``: the softplus has unit slope where
the losses are), so that the target is close to a standard normal where
the approximation holds and NUTS needs only a step size: tuned by dual
averaging during the warm-up (target acceptance 0.8), one chain after
another, each from the optimum. On the benchmark's road-unknown case (50
losses, 135 road variables, three passes) this halved the leapfrog steps
per draw, from the cap of 63 to 31.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, PRNGKeyArray
from tqdm.auto import tqdm


from ._decision import ZONE_LENGTH, exceedance_probability
from ._grid import ElementGrid
from ._loss import objective_natural
from ._optimise import Whitened, flatten, layout, strongly_typed
from ._result import require_problem

#: Steps per compiled block (the progress bar advances by blocks).
BLOCK = 25


def _weights(y, t):
    """Damage weights ``u = t·softplus(y/t)`` (≥ 0) of the sampling variables ``y``, softplus scale ``t``."""
    return t * jax.nn.softplus(y / t)


def _log_sech2(a):
    """``log sech²(a)`` for ``a ≥ 0``, written to stay finite: ``2(log 2 − a − log(1 + e^(−2a)))``."""
    return 2.0 * (math.log(2.0) - a - jnp.log1p(jnp.exp(-2.0 * a)))


def log_density(problem, params: dict) -> Float[Array, ""]:
    """Unnormalised log posterior density of the natural unknowns ``params``.

    ``params`` as ``Identification.params`` holds them: damage weights ``u``
    (≥ 0), whitened road and vehicle variables; so that
    ``log_density(result.problem, result.params)`` is the density at the
    optimum. The priors are densities of the saturated weights
    ``w = c·tanh(u/c)`` (the element losses for the per-element basis), so the
    density of ``u`` is the objective's plus the log-Jacobian of ``u → w``:

        log p(u) = −(½χ²(u) + R(u)) + Σ_k log sech²(u_k/c),   c = 1 − f_min.

    Finite for every ``u ≥ 0``, the healthy bound included.
    """
    a = params["damage"] / (1.0 - problem.basis.lower)
    return -objective_natural(problem, params) + jnp.sum(_log_sech2(a))


def _log_posterior(problem, variables: dict, t):
    """Log posterior at ``variables`` (damage as ``y`` of scale ``t``; road and vehicle whitened).

    ``log_density`` of ``u = t·softplus(y/t)`` plus ``log|du/dy| = log σ(y/t)``.
    """
    y = variables["damage"]
    return log_density(problem, {**variables, "damage": _weights(y, t)}) + jnp.sum(jax.nn.log_sigmoid(y / t))


def _scaled_log_posterior(problem_and_scale, variables: dict):
    problem, t = problem_and_scale
    return _log_posterior(problem, variables, t)


def _natural_of(w: Whitened, xi) -> dict:
    """Natural unknowns (damage weights ``u``) at whitened ``xi``."""
    v = w.params(xi)
    return {**v, "damage": _weights(v["damage"], w.problem[1])}


def _nuts(w: Whitened, step_size, max_doublings: int):
    """NUTS on ``w``: the log posterior at whitened variables (``w.problem`` = (problem, softplus scales))."""
    import blackjax

    return blackjax.nuts(lambda xi: w.fun(w.problem, w.params(xi)), step_size, jnp.ones(w.origin.size),
                         max_num_doublings=max_doublings)


@partial(jax.jit, static_argnames=("max_doublings",))
def _chain(w: Whitened, state, da_state, keys, adapt, step_size, *, max_doublings: int):
    """NUTS steps, one per key: tuning the step size by dual averaging while ``adapt`` (warm-up),
    else at the fixed ``step_size`` (draws). One compiled program serves both phases."""
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    _, update, _ = dual_averaging_adaptation(0.8)

    def body(carry, key):
        state, da = carry
        eps = jnp.where(adapt, jnp.exp(da.log_step_size), step_size)
        state, info = _nuts(w, eps, max_doublings).step(key, state)
        # A divergent transition reports acceptance 0 or NaN: either way "too large a step".
        tuned = update(da, jnp.nan_to_num(info.acceptance_rate, nan=0.0))
        da = jax.tree_util.tree_map(lambda a, b: jnp.where(adapt, a, b), tuned, da)
        return (state, da), (state.position, info.is_divergent, info.acceptance_rate, info.num_integration_steps)

    (state, da_state), out = jax.lax.scan(body, (state, da_state), keys)
    return state, da_state, out


@jax.jit
def _initial_state(w: Whitened):
    """The NUTS state at the optimum (whitened origin): its log density and gradient, compiled (run
    eagerly, the simulation's gradient would dispatch operation by operation)."""
    return _nuts(w, 0.5, 1).init(jnp.zeros(w.origin.size))


@jax.jit
def _natural(w: Whitened, xis):
    """Factors (n, n_elements) and the natural nuisance unknowns of whitened samples ``xis`` (n, P)."""
    problem = w.problem[0]

    def one(xi):
        nat = _natural_of(w, xi)
        out = {"factors": problem.factors(nat)}
        if "road" in nat:
            out["road"] = problem.road_estimate.elevation(nat["road"])
        if "vehicle" in nat:
            out["vehicle"] = problem.vehicle_estimate.values(problem.vehicle_nominal, nat["vehicle"])
        return out

    return jax.vmap(one)(xis)


def _split_rhat(x):
    """Split-R̂ (Gelman et al. 2013) of draws ``x`` (n_chains, n_samples, ...) per trailing index:
    blackjax's potential scale reduction of the chains' halves (1 where the draws do not vary)."""
    from blackjax.diagnostics import potential_scale_reduction

    n = x.shape[1] // 2
    halves = np.concatenate([x[:, :n], x[:, n:2 * n]], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.asarray(potential_scale_reduction(halves, chain_axis=0, sample_axis=1))
    return np.where(halves.var(axis=1, ddof=1).mean(axis=0) > 0, r, 1.0)


@dataclasses.dataclass(frozen=True)
class PosteriorSamples(ElementGrid):
    """Draws from the posterior of an identification (``sample_posterior``).

    ``samples`` (n_chains, n_samples, n_elements): stiffness factors;
    ``stiffness_factors`` (n_elements,) their posterior mean; ``road``
    (n_chains, n_samples, n_road) m, estimated road elevations at the
    identification's stations (``None`` when the road was not estimated);
    ``vehicle`` (n_chains, n_samples, n_vehicles, n_names) estimated vehicle
    fields in their units (``None``); ``level`` of ``interval``;
    ``element_length`` m; ``lower_bound`` f_min of the parametrisation.
    Diagnostics per chain: ``step_size``, ``acceptance`` (mean acceptance
    probability), ``divergences`` (count after the warm-up), ``mean_steps``
    (leapfrog steps per draw); ``n_girders`` as in ``Identification``.
    """

    samples: Float[np.ndarray, "n_chains n_samples n_elements"]
    stiffness_factors: Float[np.ndarray, " n_elements"]
    road: Float[np.ndarray, "n_chains n_samples n_road"] | None
    vehicle: Float[np.ndarray, "n_chains n_samples n_vehicles n_names"] | None
    level: float
    element_length: float
    lower_bound: float
    step_size: Float[np.ndarray, " n_chains"]
    acceptance: Float[np.ndarray, " n_chains"]
    divergences: Int[np.ndarray, " n_chains"]
    mean_steps: Float[np.ndarray, " n_chains"]
    n_girders: int = 1

    @property
    def flat(self) -> Float[np.ndarray, "n_chains*n_samples n_elements"]:
        """(n_chains·n_samples, n_elements) all draws."""
        return self.samples.reshape(-1, self.samples.shape[-1])

    @property
    def std(self) -> Float[np.ndarray, " n_elements"]:
        return self.flat.std(axis=0)

    def interval(self) -> tuple[Float[np.ndarray, " n_elements"], Float[np.ndarray, " n_elements"]]:
        """(lower, upper), each (n_elements,): the highest-density interval of ``level`` per element.

        The shortest interval holding ``level`` of the draws. Where fewer
        than a quarter of the draws it leaves out lie above it (below it)
        and the draws come within a tenth of its width of the bound 1
        (f_min), it is extended to that bound: the density is highest at the
        bound, as for an undamaged element whose posterior piles up at zero
        loss, where a central interval would exclude the healthy state
        itself (and the shortest window of the draws ends short of the bound
        by sampling noise, the density being flat there).
        """
        x = np.sort(self.flat, axis=0)
        n = x.shape[0]
        k = min(max(math.ceil(self.level * n), 1), n)
        width = x[k - 1:] - x[: n - k + 1]
        i = np.argmin(width, axis=0)
        cols = np.arange(x.shape[1])
        lo, hi = x[i, cols], x[i + k - 1, cols]
        few, near = 0.25 * (n - k), 0.1 * (hi - lo)
        to_lower = (i < few) & (x[0] - self.lower_bound < near)
        to_upper = (n - (i + k) < few) & (1.0 - x[-1] < near)
        return np.where(to_lower, self.lower_bound, lo), np.where(to_upper, 1.0, hi)

    @property
    def lower(self) -> Float[np.ndarray, " n_elements"]:
        """(n_elements,) lower end of ``interval``."""
        return self.interval()[0]

    @property
    def upper(self) -> Float[np.ndarray, " n_elements"]:
        """(n_elements,) upper end of ``interval``."""
        return self.interval()[1]

    @property
    def rhat(self) -> Float[np.ndarray, " n_elements"]:
        """(n_elements,) split-R̂ of the factors (≈ 1 for chains that agree; > 1.01 asks for more draws)."""
        return _split_rhat(self.samples)

    def covers(self, true_factors: Float[ArrayLike, " n_elements"]) -> Bool[np.ndarray, " n_elements"]:
        """(n_elements,) bool: the interval holds the true factor of each element."""
        t = np.asarray(true_factors, float)
        if t.shape != self.stiffness_factors.shape:
            raise ValueError(f"true_factors: must have shape {self.stiffness_factors.shape}, got {t.shape}")
        lower, upper = self.interval()
        return (t >= lower) & (t <= upper)

    def damage_probability(self, threshold: float = 0.1, zone_length: float = ZONE_LENGTH) -> float:
        """Posterior probability that some zone's mean EI loss exceeds ``threshold``, from the draws.

        The fraction of NUTS draws (all chains) whose worst run of elements
        spanning ``zone_length`` m has lost more than ``threshold`` on
        average (``inverse._decision``); with correlated draws its Monte Carlo
        error is that of the effective sample size.
        """
        return exceedance_probability(self.flat, self.element_length, threshold, zone_length, self.n_girders)

    def mean_loss(self, start: float, end: float) -> Float[np.ndarray, " n_chains*n_samples"]:
        """(n_chains·n_samples,) draws of the mean EI loss over the elements centred in [start, end] m."""
        x = self.element_centres
        inside = (x >= start) & (x <= end)
        if not inside.any():
            raise ValueError(f"start/end: no element centre lies in [{start:g}, {end:g}] m")
        return 1.0 - self.flat[:, inside].mean(axis=1)


def sample_posterior(result, *, n_samples: int = 500, n_warmup: int = 300, n_chains: int = 2,
                     key: PRNGKeyArray | None = None,
                     level: float | None = None, max_tree_depth: int = 6, progress: bool = True) -> PosteriorSamples:
    """Draw from the posterior of an ``inverse.identify`` result by NUTS (module docstring).

    ``result``: an ``inverse.Identification`` computed with
    a ``level`` (its Laplace covariance preconditions the chains).
    ``n_chains`` chains of ``n_warmup`` tuning steps and ``n_samples``
    draws, one after another, from the ``jax.random`` ``key`` (default
    ``PRNGKey(0)``). ``max_tree_depth``: at most 2^depth leapfrog steps
    (each a gradient of the whole multi-pass simulation) per draw.
    ``level``: of the highest-density intervals (default the result's).

    Cost: ``mean_steps`` gradients of all passes per draw: 5–6 on the
    tests' 4-element bridge, 15–33 on the benchmark's road-unknown case
    (50 losses and 135 road variables).
    """
    try:
        import blackjax  # noqa: F401
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError('sample_posterior needs blackjax: pip install "vbijax[sampling]"') from None
    level = _checked_options(result, n_samples, n_warmup, n_chains, max_tree_depth, level)
    key = jax.random.PRNGKey(0) if key is None else key
    w = _target(result)
    chains = []
    bar = tqdm(total=n_chains * (n_warmup + n_samples), desc="posterior", disable=not progress, leave=False)
    try:
        for ck in jax.random.split(key, n_chains):
            chains.append(_one_chain(w, ck, n_warmup, n_samples, max_tree_depth, bar))
    finally:
        bar.close()
    return _samples(w, chains, result, level)


def _checked_options(result, n_samples, n_warmup, n_chains, max_tree_depth, level) -> float:
    """``sample_posterior``'s arguments checked; returns the interval level."""
    require_problem(result, "an inverse.Identification from inverse.identify")
    if result.posterior is None:
        raise ValueError("result: computed with level=None (no posterior); the sampler is preconditioned by the "
                         "Laplace covariance, rerun identify with a level (e.g. the default 0.9)")
    for name, val, lo in (("n_samples", n_samples, 2), ("n_warmup", n_warmup, 0), ("n_chains", n_chains, 1),
                          ("max_tree_depth", max_tree_depth, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise ValueError(f"{name}: must be an integer >= {lo}, got {val!r}")
    if max_tree_depth > 12:
        raise ValueError(f"max_tree_depth: must be <= 12 (2^12 gradients per draw), got {max_tree_depth}")
    level = (result.level or 0.9) if level is None else level
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: must lie in (0, 1), got {level!r}")
    return level


def _target(result) -> Whitened:
    """The whitened log posterior the chains sample: the softplus-scaled damage weights and the other
    unknowns about the optimum, preconditioned by the Laplace covariance (module docstring)."""
    problem = result.problem.with_noise(result.noise)
    nat = {k: jnp.asarray(v) for k, v in result.params.items()}
    sd = result.posterior.slices["damage"]
    cov = np.asarray(result.posterior.covariance)
    t = jnp.asarray(np.clip(np.sqrt(np.clip(np.diag(cov)[sd], 0.0, None)), 1e-3, 0.5))
    v = nat["damage"] / t
    # Inverse softplus, stable for large v; an undamaged weight (u → 0, y → −∞) starts at −2t,
    # inside the posterior's bulk.
    y = t * (v + jnp.log(-jnp.expm1(-v)))
    start = {**nat, "damage": jnp.maximum(jnp.nan_to_num(y, nan=-jnp.inf), -2.0 * t)}
    chol = np.linalg.cholesky(0.5 * (cov + cov.T) + 1e-12 * np.trace(cov) / cov.shape[0] * np.eye(cov.shape[0]))
    return Whitened((problem, t), flatten(start), jnp.asarray(chol), _scaled_log_posterior, layout(start))


def _blocks(n: int) -> list[int]:
    return [BLOCK] * (n // BLOCK) + ([n % BLOCK] if n % BLOCK else [])


def _one_chain(w, key, n_warmup: int, n_samples: int, max_tree_depth: int, bar) -> dict:
    """One chain from the optimum: ``n_warmup`` step-size adaptation steps, then ``n_samples`` draws
    (``xi`` (n_samples, P) whitened), with its divergences, acceptance, mean steps and step size."""
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    init_da, _, final_da = dual_averaging_adaptation(0.8)
    state = _initial_state(w)
    if not np.isfinite(float(state.logdensity)):
        raise ValueError("result: the log posterior is not finite at the optimum")
    # One signature for every block, warm-up and draws alike: one compilation of the chain.
    state, da = strongly_typed((state, init_da(0.5)))
    half = jnp.asarray(0.5, dtype=state.logdensity.dtype)
    blocks_w, blocks_s = _blocks(n_warmup), _blocks(n_samples)
    keys = iter(jax.random.split(key, len(blocks_w) + len(blocks_s)))
    for n in blocks_w:
        state, da, _ = _chain(w, state, da, jax.random.split(next(keys), n), jnp.asarray(True),
                              half, max_doublings=max_tree_depth)
        bar.update(n)
    eps = final_da(da) if n_warmup else half
    parts = []
    for n in blocks_s:
        state, da, part = _chain(w, state, da, jax.random.split(next(keys), n), jnp.asarray(False),
                                 jnp.asarray(eps, dtype=half.dtype), max_doublings=max_tree_depth)
        parts.append(part)
        bar.update(n)
    xs, div, acc, steps = (list(column) for column in zip(*parts))
    return {"xi": jnp.concatenate(xs), "div": int(np.sum(np.concatenate([np.asarray(d) for d in div]))),
            "acc": float(np.mean(np.concatenate([np.asarray(a) for a in acc]))),
            "steps": float(np.mean(np.concatenate([np.asarray(s) for s in steps]))), "eps": float(eps)}


def _samples(w, chains: list[dict], result, level: float) -> PosteriorSamples:
    """The chains' draws as natural unknowns, packed as ``PosteriorSamples``."""
    draws = _natural(w, jnp.concatenate([c["xi"] for c in chains]))
    shape = (len(chains), chains[0]["xi"].shape[0])
    factors = np.asarray(draws["factors"]).reshape(shape + (-1,))
    road = np.asarray(draws["road"]).reshape(shape + (-1,)) if "road" in draws else None
    vehicle = np.asarray(draws["vehicle"]).reshape(shape + np.shape(draws["vehicle"])[1:]) if "vehicle" in draws \
        else None
    return PosteriorSamples(
        samples=factors, stiffness_factors=factors.reshape(-1, factors.shape[-1]).mean(axis=0), road=road,
        vehicle=vehicle, level=float(level), element_length=float(result.element_length),
        lower_bound=float(result.problem.basis.lower),
        step_size=np.asarray([c["eps"] for c in chains]), acceptance=np.asarray([c["acc"] for c in chains]),
        divergences=np.asarray([c["div"] for c in chains]), mean_steps=np.asarray([c["steps"] for c in chains]),
        n_girders=int(result.n_girders),
    )
