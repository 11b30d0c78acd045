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


def misfit_warnings(problem, chi2_per_channel) -> list:
    """One sentence per pass and channel whose χ²/datum exceeds ``CHI2_LIMIT``."""
    out = []
    for i, (info, chi2) in enumerate(zip(problem.passes, chi2_per_channel)):
        for name, value in zip(problem.channel_names(info), np.atleast_1d(chi2)):
            if value > CHI2_LIMIT:
                out.append(f"χ²/datum {value:.3g} > {CHI2_LIMIT:g} on pass {i} ({info.speed:g} m/s) {name}: the "
                           "model does not fit these data to their noise level (model error, a wrong road or "
                           "noise level); the zones and intervals assume that it does")
    return out


def discrepancy_warnings(problem, chi2_noise) -> list:
    """One sentence per channel with an estimated model discrepancy (``inverse._discrepancy``).

    ``chi2_noise``: per pass (n_ch,), χ²/datum at the answer against the
    noise alone. The answer's likelihood includes the discrepancy, so its
    intervals widen with it; but the model does not explain these data, and
    the user is told so, with the level, the band and the evidence.
    """
    level = problem.discrepancy
    if level is None or not level.active:
        return []
    out = []
    for ch in level.channels:
        if not np.any(np.asarray(level.psd[level.channels.index(ch)]) > 0):
            continue
        seen = []  # (pass, χ²/datum against the noise alone, noise level) of every pass recording ch
        for i, (info, c, s) in enumerate(zip(problem.passes, chi2_noise, problem.sigmas)):
            names = problem.channel_names(info)
            if ch in names:
                seen.append((i, float(c[names.index(ch)]), float(s[names.index(ch)])))
        worst = max(seen, key=lambda t: t[1])
        noise = float(np.sqrt(np.mean([t[2] ** 2 for t in seen])))
        rms = level.rms(ch)
        lo, hi = level.strongest_band(ch)
        out.append(f"model error on {ch}: χ²/datum against the noise alone up to {worst[1]:.3g} (pass {worst[0]}); "
                   f"a model discrepancy of RMS {rms:.3g} ({rms / noise:.3g}× the noise level), strongest at "
                   f"{lo:.3g}–{hi:.3g} Hz, was estimated and is part of the likelihood: the intervals include it, "
                   "but the model does not explain these data")
    return out


def noise_estimate_warnings(measurements) -> list:
    """One sentence per pass and channel whose noise level is estimated from a band that is not white.

    ``measurements``: the identification's ``inverse.Measurement`` s. Where a
    level is estimated (``Measurement.noise_known`` false), the bands that
    ``inverse.estimate_noise`` reads should agree; where they fall with
    frequency beyond their sampling scatter (``inverse._measurement.noise_whiteness``),
    the vehicle's own response lies above the sensor floor there, the
    estimate is an upper bound, and the channel weighs less in the fit than
    its sensor's noise would make it.
    """
    from ._measurement import noise_band_edges, noise_whiteness

    out = []
    for i, m in enumerate(measurements):
        if m.noise_known:
            continue
        acc = np.asarray(m.vehicle_acceleration)
        ratio, limit = noise_whiteness(acc, m.dt, m.cutoff)
        edges = noise_band_edges(acc.shape[0], m.dt, m.cutoff) / (acc.shape[0] * m.dt)  # Hz
        level = m.noise_level()
        for j, name in enumerate(m.channels):
            if ratio[j] > limit[j]:
                out.append(f"the noise level of {name} on pass {i} ({m.speed:g} m/s), {level[j]:.3g}, is estimated "
                           f"from a band that is not white: its level changes {ratio[j]:.3g}× between "
                           f"{edges[0]:.0f} and {edges[-1]:.0f} Hz, so the vehicle's own response is above the sensor "
                           "floor there and the estimate is an upper bound (the channel weighs less than its "
                           "sensor's noise would make it); give Measurement(noise=...) from the sensor")
    return out


def diagnose(problem, chi2_per_channel, factors, lower_bound: float, stages: dict, chi2_noise=None) -> list:
    """Every finding about a finished identification, as sentences (module docstring).

    ``chi2_per_channel``: per pass (n_ch,); ``factors`` (n_elements,) and the
    parametrisation's ``lower_bound`` f_min; ``stages``: name → ``(converged,
    iterations, cap)`` of each optimisation stage that ran; ``chi2_noise``
    per pass (n_ch,) χ²/datum against the noise alone, for a problem with a
    model discrepancy.
    """
    out = misfit_warnings(problem, chi2_per_channel)
    if chi2_noise is not None:
        out += discrepancy_warnings(problem, chi2_noise)
    for name, (converged, iterations, cap) in stages.items():
        if not converged:
            reason = f"at its iteration cap ({cap})" if iterations >= cap else f"after {iterations} iterations"
            out.append(f"the {name} stage stopped {reason} before meeting its tolerance; its optimum is not certain")
    pinned = np.flatnonzero(np.asarray(factors) <= lower_bound + AT_BOUND)
    if pinned.size:
        n_lines = getattr(problem, "n_lines", 1)
        which = (f"element(s) {pinned.tolist()}" if n_lines == 1 else "(girder, element) " + ", ".join(
            str(divmod(int(e), np.size(factors) // n_lines)) for e in pinned))
        out.append(f"the stiffness factor of {which} sits at its lower bound {lower_bound:g}: "
                   "the data ask for more loss than the parametrisation allows")
    return out
