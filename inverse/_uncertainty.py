"""Laplace (Gauss–Newton) approximation of the posterior at the optimum.

With the weighted residuals ``ε(θ)`` (N,) and the penalty ``R(θ)`` in the
natural unknowns θ (damage weights u, whitened vehicle and road variables),
the objective ``½‖ε‖² + R`` has the Gauss–Newton Hessian

    H = JᵀJ + ∇²R,   J = ∂ε/∂θ (N × P, by forward mode: P ≪ N),

and the posterior is approximated by ``N(θ*, H⁻¹)``. The damage block is
mapped to the element factors by the delta method, ``Σ_f = G Σ_uu Gᵀ`` with
``G = ∂f/∂u`` at u*; nuisance unknowns are marginalised by taking the block.
The interval of level ``p`` is ``f ± z_p σ_f`` (z = 1.645 for 90 %) clipped
to the admissible range [f_min, 1]. Where the noise level was estimated, it
is re-estimated from the residuals at the optimum, per pass and channel
(``s² = mean ε²``, so that each block has unit χ² per datum); this folds any
model error into the noise, which makes the interval honest about it to
first order.

The approximation is local: it ignores the bound u ≥ 0 (the interval is
clipped instead) and treats the frequency-limited misfit as the likelihood
of the data it keeps.

Two priors have a kink, where a local curvature says nothing about their
width (``kink_curvature``): the smoothed total variation
``tv·(√(d² + ε²) − ε)`` has curvature ``tv/ε`` (2·10⁴ by default) at a zero
difference, an artefact of ε that locks neighbouring elements of a plateau
together ~100× more tightly than its double-exponential prior does (the
intervals of a zone's elements then shrink to that of their common level),
and the sparsity term ``l1·(1 − f)`` is linear though it confines an
undamaged loss to ~1/l1. Near their kinks (within three prior scales) both
enter ``H`` as Gaussians of the priors' own variances: ``2/tv²`` per
difference and ``1/l1²`` per loss. On the campaign's coverage benchmark
(docs' identification page) the 90 % intervals held the true factor of
79 % of the elements the zones reach with the curvature of ε, and 92 %
with the priors' variances.
"""

from __future__ import annotations

import dataclasses
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float


from ._loss import Problem
from ._parametrisation import Regularisation

def _keys(nat):
    # Sorted, the order of inverse._optimise.flatten.
    return tuple(sorted(nat))


@jax.jit
def _linearise(problem: Problem, nat: dict):
    def flat(n):
        return jnp.concatenate([b.ravel() for b in problem.residual_blocks(n)])

    def flat_twice(n):
        v = flat(n)
        return v, v

    # The residuals come out of the Jacobian's own primal pass (its aux): one simulation, not two.
    jac, r = jax.jacfwd(flat_twice, has_aux=True)(nat)
    hess = jax.hessian(problem.penalty)(nat)
    g = jax.jacfwd(problem.basis.factors_from_weights)(nat["damage"])
    return r, jac, hess, g


@dataclasses.dataclass(frozen=True)
class Posterior:
    """Laplace posterior summary.

    ``std``, ``lower``, ``upper`` (n_elements,): standard deviation and
    interval of level ``level`` of the stiffness factors; ``factor_covariance``
    (n_elements, n_elements); ``covariance`` (P, P) of the natural unknowns in
    the order of ``slices`` (name → slice); ``noise_scale``: per pass, the
    factor (n_ch,) applied to the noise levels (1 where they were given);
    ``chi2_per_channel``: per pass (n_ch,), the mean squared weighted
    residual of each channel at the optimum with the noise levels given to
    it; ``chi2_per_datum`` per pass, their mean.
    """

    std: Float[np.ndarray, " n_elements"]
    lower: Float[np.ndarray, " n_elements"]
    upper: Float[np.ndarray, " n_elements"]
    level: float
    factor_covariance: Float[np.ndarray, "n_elements n_elements"]
    covariance: Float[np.ndarray, "n_params n_params"]
    slices: dict[str, slice]
    noise_scale: tuple[Float[np.ndarray, " _n_ch"], ...]
    chi2_per_channel: tuple[Float[np.ndarray, " _n_ch"], ...]

    @property
    def chi2_per_datum(self) -> tuple[float, ...]:
        return tuple(float(np.mean(c)) for c in self.chi2_per_channel)

    def block_std(self, name: str) -> Float[np.ndarray, " n_block"]:
        """Posterior standard deviations of one group of natural unknowns."""
        s = self.slices[name]
        return np.sqrt(np.clip(np.diag(self.covariance)[s], 0.0, None))

    def block_covariance(self, name: str) -> Float[np.ndarray, "n_block n_block"]:
        s = self.slices[name]
        return self.covariance[s, s]


def gauss_newton(problem: Problem, nat: dict, rescale=None):
    """Gauss–Newton Hessian ``JᵀJ + ∇²R`` at ``nat`` (P, P), natural unknowns, keys sorted.

    ``rescale``: per pass, whether to re-estimate its noise from the
    residuals (``None``: no pass). Returns ``(H, slices, noise_scale, G, chi2)``
    with ``slices`` name → slice of the flat unknowns, ``noise_scale`` per
    pass (n_ch,) of its recorded channels' noise levels, ``G = ∂f/∂u``
    (n_elements, n_basis) and ``chi2`` per pass the mean squared weighted
    residual of each column (``Problem.n_columns``), before any rescaling.
    """
    rescale = (False,) * len(problem.passes) if rescale is None else tuple(rescale)
    if any(rescale) and problem.misfit.response == "contact":
        raise ValueError("rescale: the contact-point response is weighted by the DOFs' noise levels through its "
                         "transfer function; they are not re-estimated from its residuals")
    r, jac, hess, g = _linearise(problem, nat)
    r = np.asarray(r)
    keys = _keys(nat)
    sizes = [int(np.size(nat[k])) for k in keys]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    slices = {k: slice(int(offsets[i]), int(offsets[i + 1])) for i, k in enumerate(keys)}
    j = np.concatenate([np.asarray(jac[k]).reshape(r.size, -1) for k in keys], axis=1)
    h_prior = np.block([[np.asarray(hess[a][b]).reshape(np.size(nat[a]), np.size(nat[b])) for b in keys]
                        for a in keys])
    # Rows of each pass and channel (blocks are raveled row-major: channel fastest).
    scale_rows = np.ones(r.size)
    noise_scale, chi2 = [], []
    start = 0
    for info, do in zip(problem.passes, rescale):
        n_ch = problem.n_columns(info)
        m = problem.misfit_rows(info)
        block = r[start:start + m * n_ch].reshape(m, n_ch)
        s = np.sqrt(np.mean(block**2, axis=0)) if do else np.ones(n_ch)
        s = np.where(s > 0, s, 1.0)
        scale_rows[start:start + m * n_ch] = np.tile(1.0 / s, m)
        noise_scale.append(s if do else np.ones(len(info.channels)))  # per recorded channel's noise level
        chi2.append(np.mean(block**2, axis=0))
        start += m * n_ch
    j = j * scale_rows[:, None]
    h = j.T @ j + 0.5 * (h_prior + h_prior.T)
    return 0.5 * (h + h.T), slices, tuple(noise_scale), np.asarray(g), tuple(chi2)


def kink_curvature(problem: Problem, nat: dict) -> Float[np.ndarray, "n_basis n_basis"]:
    """What ``laplace`` adds to the Gauss–Newton Hessian's damage block (module docstring): near each
    kink of the total variation and the sparsity term, the Hessian of a Gaussian of the prior's variance
    less the Hessian of the smoothed prior, in the damage weights u (n_basis, n_basis).

    A difference ``d`` of neighbouring factors along a line is near its kink where ``|d| < 3/tv`` and
    gets the precision ``tv²/2``; a loss ``1 − f`` where ``l1·(1 − f) < 3`` gets ``l1²``.
    """
    reg, basis = problem.regularisation, problem.basis
    u = jnp.asarray(nat["damage"])
    lines = (problem.n_lines, -1)
    f = np.asarray(basis.factors_from_weights(u)).reshape(lines)
    extra = np.zeros((u.size, u.size))
    if reg.tv:
        smoothed = Regularisation(tv=reg.tv, tv_smoothing=reg.tv_smoothing)  # the total variation alone
        near = np.where(np.abs(np.diff(f, axis=1)) < 3.0 / reg.tv, 0.5 * reg.tv**2, 0.0)

        def gauss_minus_smoothed(x):
            g = jnp.reshape(basis.factors_from_weights(x), lines)
            return 0.5 * jnp.sum(near * jnp.diff(g, axis=1) ** 2) - smoothed.penalty(g)

        extra += np.asarray(jax.hessian(gauss_minus_smoothed)(u))
    l1 = np.asarray(problem.sparsity if problem.sparsity is not None else reg.sparsity(f.size), float).reshape(lines)
    near = np.where((1.0 - f) * l1 < 3.0, l1**2, 0.0)
    if np.any(near > 0):
        extra += np.asarray(jax.hessian(
            lambda x: 0.5 * jnp.sum(near * (1.0 - jnp.reshape(basis.factors_from_weights(x), lines)) ** 2))(u))
    return extra


def inverse_sqrt(h, floor: float = 1e-10):
    """Symmetric ``H^(−1/2)`` with eigenvalues floored at ``floor·max``."""
    w, v = np.linalg.eigh(h)
    w = np.maximum(w, floor * max(float(w.max()), 1e-300))
    return (v / np.sqrt(w)) @ v.T


def laplace(problem: Problem, nat: dict, *, level: float = 0.9, rescale=None) -> Posterior:
    """Laplace approximation at the optimum ``nat`` (natural unknowns): ``N(θ*, H⁻¹)`` with the Gauss–Newton
    ``H`` and, near their kinks, the total variation and sparsity priors' own variances (module docstring).

    ``rescale``: per pass, whether to re-estimate its noise from the
    residuals (default: every pass whose noise levels were estimated from
    its record, ``Problem.noise_known``; none for the contact-point response).
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: must lie in (0, 1), got {level!r}")
    if rescale is None:
        known = problem.noise_known or (False,) * len(problem.passes)
        # The contact-point response's weights are the DOFs' levels through H: nothing to rescale per column.
        rescale = tuple(not k and problem.misfit.response != "contact" for k in known)
    rescale = tuple(rescale)
    h, slices, noise_scale, g, chi2 = gauss_newton(problem, nat, rescale)
    sd = slices["damage"]
    h[sd, sd] += kink_curvature(problem, nat)
    w, v = np.linalg.eigh(0.5 * (h + h.T))
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1e-300))
    cov = (v / w) @ v.T
    cov_f = g @ cov[sd, sd] @ g.T
    std = np.sqrt(np.clip(np.diag(cov_f), 0.0, None))
    f = np.asarray(problem.factors(nat))
    z = NormalDist().inv_cdf(0.5 + 0.5 * level)
    lo_bound = float(problem.basis.lower)
    lower = np.clip(f - z * std, lo_bound, 1.0)
    upper = np.clip(f + z * std, lo_bound, 1.0)
    return Posterior(std, lower, upper, level, cov_f, cov, slices, noise_scale, chi2)
