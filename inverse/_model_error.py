"""The model-discrepancy stage of an identification: estimate the level, continue the fit, repeat.

Between ``fit`` and ``refit_zones``: at the fit's answer the residuals give
the discrepancy level (``inverse._discrepancy``, empirical Bayes); the fit
then goes on from its optimum with the misfit whitened by noise and
discrepancy together, and the level is estimated again at the new answer,
``Discrepancy.rounds`` times. The problem carries the level's bands at zero
from before the first fit (``with_discrepancy``), so the stage changes values,
not structure, and runs the fit's compiled step. Where the noise explains the
residuals nothing changes: the level stays zero and the fit is returned as
it is. The first estimate is always made (one simulation of every pass): a
model error confined to a band (an undamped vehicle mode the model puts at a
slightly wrong frequency) can stay within the noise of the overall χ²/datum
of tens of thousands of data yet be many times the noise in its band, where
the per-band test sees it.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ._discrepancy import Discrepancy, DiscrepancyLevel, coefficient_frequencies, estimate_level, level_bands
from ._fit import Fit, _best_start
from ._loss import Misfit, Problem, objective
from ._optimise import minimise
from ._problem import checked


@jax.jit
def noise_residuals(problem: Problem, nat: dict):
    """Residual blocks at ``nat`` whitened by the noise alone (any discrepancy set aside), per pass."""
    return dataclasses.replace(problem, discrepancy=None).residual_blocks(nat)


def check_channel_units(problem: Problem) -> None:
    """Refuse the contact-point response, whose whitened columns have no noise level of their own to scale a
    discrepancy by (``inverse._loss``)."""
    if problem.misfit.response == "contact":
        raise ValueError("discrepancy: the model discrepancy is estimated per recorded channel against its noise "
                         "level; the contact-point response (Misfit(response='contact')) is weighted by the DOFs' "
                         "noise through its transfer function instead; give discrepancy=None")


def with_discrepancy(problem: Problem, settings: Discrepancy | None = None) -> Problem:
    """``problem`` with its model-discrepancy leaves, zero, on the bands of ``settings`` (no simulation).

    A zero level leaves the likelihood as it was (the residuals whitened by σ alone, in the DFT basis:
    the same χ² by Parseval). Given before the first fit, it lets the fit, the discrepancy stage and
    the refit run one compiled optimiser step: ``fit_discrepancy`` then changes the level's values,
    not the problem's structure. ``inverse.identify`` does so.
    """
    settings = checked("discrepancy", settings, Discrepancy, Discrepancy())
    check_channel_units(problem)
    spectral = Misfit("frequency", problem.misfit.band)
    names = [problem.channel_names(info) for info in problem.passes]
    freqs = [coefficient_frequencies(spectral, info.n, problem.dt * info.stride) for info in problem.passes]
    return dataclasses.replace(problem, discrepancy=level_bands(names, freqs, settings))


def estimate_discrepancy(problem: Problem, nat: dict, settings: Discrepancy | None = None) -> DiscrepancyLevel:
    """The discrepancy level per channel at the natural unknowns ``nat`` (one simulation of every pass).

    Residuals are taken over the misfit's band (all frequencies for a
    time-domain misfit) in the orthonormal DFT basis, in the channels' units.
    """
    settings = checked("discrepancy", settings, Discrepancy, Discrepancy())
    spectral = Misfit("frequency", problem.misfit.band)
    names, residuals, freqs, rates = [], [], [], []
    for block, sig, info in zip(noise_residuals(problem, nat), problem.sigmas, problem.passes):
        dt = problem.dt * info.stride
        r = np.asarray(block) * np.asarray(sig)
        if problem.misfit.domain == "time":
            r = np.asarray(spectral.transform(r, dt))
        names.append(problem.channel_names(info))
        residuals.append(r)
        freqs.append(coefficient_frequencies(spectral, info.n, dt))
        rates.append(1.0 / dt)
    return estimate_level(names, residuals, [np.asarray(s) for s in problem.sigmas], freqs, rates, settings)


def fit_discrepancy(problem: Problem, result: Fit, settings: Discrepancy | None = None, *,
                    progress: bool = True) -> tuple[Problem, Fit]:
    """Estimate the model discrepancy at ``result`` and continue the fit with it: ``(problem, fit)``.

    Each of ``settings.rounds`` rounds re-estimates the level at the current
    answer and, when it is non-zero, goes on from every start's optimum with
    the same preconditioner. A ``problem`` without discrepancy leaves gets
    them first (``with_discrepancy``; its step then compiles anew: give them
    before the fit, as ``identify`` does, to run one compiled step).
    Returns ``(problem, result)`` unchanged when the noise explains the
    residuals.
    """
    settings = checked("discrepancy", settings, Discrepancy, Discrepancy())
    check_channel_units(problem)
    given = problem
    if problem.discrepancy is None:
        problem = with_discrepancy(problem, settings)
    for _ in range(settings.rounds):
        level = estimate_discrepancy(problem, problem.natural_from_free(result.free), settings)
        if not level.active and not problem.discrepancy.active:
            return given, result  # the noise explains the residuals in every band
        problem = dataclasses.replace(problem, discrepancy=level)
        trace = minimise(objective, problem, result.trace.params, result.optimiser,
                         precondition=result.precondition, progress=progress, desc="discrepancy")
        result = Fit("discrepancy", trace, _best_start(trace), result.optimiser, result.precondition,
                     previous=result)
    return problem, result
