"""Checks of an identification that say when its answer should not be trusted.

A fit can end confidently wrong: a model that cannot reproduce the data (the
wrong road, model error far above the sensor floor, a wrong noise level), an
optimiser stopped at its cap, a factor pinned at its bound. ``diagnose``
turns each such finding into a sentence; ``inverse.identify`` stores them in
``Identification.warnings`` and issues each as an ``IdentificationWarning``.

The fit check is the whitened residual's mean square per pass and channel,
``χ²/datum = mean(((a_model − a_meas)/σ)²)`` with the noise levels as given or
first estimated: about 1 where the model fits to the noise, and above
``CHI2_LIMIT`` a misfit that noise alone explains with negligible probability
(for ``n`` data the mean of ``n`` unit χ² variables has standard deviation
``√(2/n)``: 0.03 for 2000 samples).
"""

from __future__ import annotations

import numpy as np

#: χ²/datum above which a pass's channel is reported as not fitted.
CHI2_LIMIT = 3.0
#: Distance (in factor) from the lower bound within which a factor is reported as sitting at it.
AT_BOUND = 1e-3


class IdentificationWarning(UserWarning):
    """An identification whose answer the data contradict, or that did not finish (``inverse._diagnostics``)."""


def _channel_names(problem, info) -> list:
    names = problem.vehicles[info.vehicle].dof_names
    return [names[c] for c in info.channels]


def misfit_warnings(problem, chi2_per_channel) -> list:
    """One sentence per pass and channel whose χ²/datum exceeds ``CHI2_LIMIT``."""
    out = []
    for i, (info, chi2) in enumerate(zip(problem.passes, chi2_per_channel)):
        for name, value in zip(_channel_names(problem, info), np.atleast_1d(chi2)):
            if value > CHI2_LIMIT:
                out.append(f"χ²/datum {value:.3g} > {CHI2_LIMIT:g} on pass {i} ({info.speed:g} m/s) {name}: the "
                           "model does not fit these data to their noise level (model error, a wrong road or "
                           "noise level); the zones and intervals assume that it does")
    return out


def diagnose(problem, chi2_per_channel, factors, lower_bound: float, stages: dict) -> list:
    """Every finding about a finished identification, as sentences (module docstring).

    ``chi2_per_channel``: per pass (n_ch,); ``factors`` (n_elements,) and the
    parametrisation's ``lower_bound`` f_min; ``stages``: name → ``(converged,
    iterations, cap)`` of each optimisation stage that ran.
    """
    out = misfit_warnings(problem, chi2_per_channel)
    for name, (converged, iterations, cap) in stages.items():
        if not converged:
            reason = f"at its iteration cap ({cap})" if iterations >= cap else f"after {iterations} iterations"
            out.append(f"the {name} stage stopped {reason} before meeting its tolerance; its optimum is not certain")
    pinned = np.flatnonzero(np.asarray(factors) <= lower_bound + AT_BOUND)
    if pinned.size:
        out.append(f"the stiffness factor of element(s) {pinned.tolist()} sits at its lower bound {lower_bound:g}: "
                   "the data ask for more loss than the parametrisation allows")
    return out
