"""Where in frequency a fit leaves misfit: the spectrum of the whitened residual per pass and channel.

For pass ``i`` and channel ``c`` the whitened residual ``ε_k = (a_model −
a_meas)(t_k)/σ_c`` over its ``n`` compared samples (time domain, whatever the
fit's misfit) has the periodogram

    p_j = |E_j|² / n,   E = rfft(ε),   f_j = j/(n·Δt),

normalised so that white noise at the stated level has ``E[p_j] = 1`` in every
bin (``p_j ~ χ²₂/2`` inside the band). By Parseval the mean of ``p`` with the
one-sided weights (1 at f = 0 and at Nyquist, 2 between) over ``n`` equals
χ²/datum. Bins far above 1 show the frequencies the model does not explain
(model error, an unknown road's band, a wrong noise level). For the
contact-point response (``Misfit(response="contact")``) the spectrum is that
of its whitened columns at the misfit's interior bins, ``p_j = |ε̂_j|²/2`` of
the complex whitened coefficient (``inverse._loss``), again 1 on average for
noise alone.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from ._result import require_problem


def periodogram(residual: Float[np.ndarray, "n n_ch"], dt: float):
    """``(f (n_f,) Hz, p (n_f, n_ch))``: the normalised periodogram of whitened ``residual`` (module docstring)."""
    r = np.asarray(residual, float)
    if r.ndim != 2 or r.shape[0] < 2:
        raise ValueError(f"residual: must be (n >= 2, n_ch), got shape {r.shape}")
    n = r.shape[0]
    return np.fft.rfftfreq(n, dt), np.abs(np.fft.rfft(r, axis=0)) ** 2 / n


def one_sided_weights(n: int) -> Float[np.ndarray, " n_f"]:
    """Weights of the rfft bins of an ``n``-sample record that make ``Σ w p / n`` the mean square (Parseval)."""
    w = np.full(n // 2 + 1, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    return w


def residual_spectra(result) -> list:
    """Per pass: ``(f (n_f,) Hz, p (n_f, n_ch))`` of the whitened residual at ``result``'s answer.

    ``result``: an ``inverse.Identification`` (its ``problem`` and natural
    unknowns ``params``); the noise levels are those the fit was weighted by
    (``Problem.sigmas``), so that ``Σ w p / n`` per channel is
    ``result.chi2_per_channel`` of an identification without re-estimated
    noise. One simulation of every pass.
    """
    problem = require_problem(result).problem
    nat = {k: np.asarray(v) for k, v in result.params.items()}
    if problem.misfit.response == "contact":
        return _contact_spectra(problem, nat)
    out = []
    for model, rec, sig, info in zip(problem.simulate(nat), problem.records, problem.sigmas, problem.passes):
        eps = (np.asarray(model) - np.asarray(rec)) / np.asarray(sig)
        out.append(periodogram(eps, problem.dt * info.stride))
    return out


def _contact_spectra(problem, nat: dict) -> list:
    """``residual_spectra`` of the contact-point response: its whitened columns at the interior bins."""
    out = []
    for block, info in zip(problem.residual_blocks(nat), problem.passes):
        dt = problem.dt * info.stride
        bins, _ = problem.misfit.interior_bins(info.n, dt)
        b = np.asarray(block)
        re, im = b[:bins.size], b[bins.size:]
        out.append((np.fft.rfftfreq(info.n, dt)[bins], 0.5 * (re**2 + im**2)))
    return out
