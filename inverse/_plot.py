"""Figures of an identification: identified vs true stiffness factors with the interval band, and the
spectra of its whitened residuals."""

from __future__ import annotations

import numpy as np


def _plt():
    import sys

    import matplotlib

    # Headless unless a notebook kernel is driving the figures.
    if "ipykernel" not in sys.modules and matplotlib.get_backend().lower() != "agg":
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _steps(edges, values):
    """Step-plot coordinates of a piecewise-constant field on element ``edges``."""
    return np.repeat(edges, 2)[1:-1], np.repeat(values, 2)


def _girder_row(result, girder):
    """The index of the girder drawn on a grillage (default: the one with the largest loss), and a function
    taking (n_girders·k,) arrays to that girder's (k,)."""
    if result.n_girders == 1:
        return None, lambda a: np.asarray(a, float)
    g = int(np.argmin(result.girder_factors.min(axis=1))) if girder is None else int(girder)
    if not 0 <= g < result.n_girders:
        raise ValueError(f"girder: must lie in [0, {result.n_girders - 1}], got {girder!r}")
    return g, lambda a: np.reshape(np.asarray(a, float), (result.n_girders, -1))[g]


def plot_identification(result, true_factors=None, ax=None, title: str = "", posterior=None,
                        girder: int | None = None):
    """Identified stiffness factors per element (step line), the Laplace band and the truth.

    ``result``: an ``inverse.Identification``; ``true_factors``
    (n_elements of the result, or any other count over the same span; on a
    grillage that many per girder, girder by girder) drawn
    dashed; ``ax`` an existing axes; ``posterior``: optional
    ``inverse.PosteriorSamples`` of the same result, whose mean and
    highest-density band are drawn beside the Laplace ones. The zone
    threshold is drawn as a dotted line at ``1 − threshold``. On a grillage
    one ``girder`` is drawn (default: the one with the largest loss).
    Returns the figure.
    """
    plt = _plt()
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 3.6), constrained_layout=True)
    else:
        fig = ax.figure
    g, row = _girder_row(result, girder)
    edges = np.arange(result.n_elements + 1) * result.element_length
    if result.lower is not None:
        xs, lo = _steps(edges, row(result.lower))
        _, hi = _steps(edges, row(result.upper))
        ax.fill_between(xs, lo, hi, color="C0", alpha=0.25, lw=0,
                        label=f"{100 * result.level:.0f} % interval (Laplace)")
    if posterior is not None:
        if posterior.n_elements != result.n_elements:
            raise ValueError(f"posterior: {posterior.n_elements} elements, the result has {result.n_elements}")
        lo, hi = posterior.interval()
        xs, lo = _steps(edges, row(lo))
        _, hi = _steps(edges, row(hi))
        ax.fill_between(xs, lo, hi, color="C1", alpha=0.2, lw=0,
                        label=f"{100 * posterior.level:.0f} % interval (posterior draws)")
        _, m = _steps(edges, row(posterior.stiffness_factors))
        ax.plot(xs, m, color="C1", lw=1.2, ls="-.", label="posterior mean")
    xs, f = _steps(edges, row(result.stiffness_factors))
    ax.plot(xs, f, color="C0", lw=1.6, label="identified")
    if true_factors is not None:
        t = row(true_factors)
        te = np.linspace(0.0, result.length, t.size + 1)
        xt, ft = _steps(te, t)
        ax.plot(xt, ft, color="k", lw=1.2, ls="--", label="true")
    ax.axhline(1.0 - result.threshold, color="C3", lw=0.8, ls=":", label=f"zone threshold ({100 * result.threshold:.0f} %)")
    ax.set_xlim(0.0, result.length)
    ax.set_xlabel("position along the span (m)" if g is None else f"position along girder {g} (m)")
    ax.set_ylabel("EI factor")
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return fig


def plot_residual_spectrum(result, pass_index: int = 0, ax=None, smooth: int = 8):
    """Periodogram of the whitened residual of one pass, every channel, against the noise level 1.

    ``result``: an ``inverse.Identification``; ``pass_index``: which pass;
    ``smooth``: bins averaged per plotted point (a periodogram bin scatters
    by ~100 %). Normalised so that white noise at the stated level lies at 1
    (``inverse._residual``): a channel above 1 over a band is misfit there.
    Returns the figure.
    """
    from vbijax import check_int

    from ._residual import residual_spectra

    spectra = residual_spectra(result)
    pass_index = check_int("pass_index", pass_index, 0)
    if pass_index >= len(spectra):
        raise ValueError(f"pass_index: must be < {len(spectra)} (passes of the result), got {pass_index}")
    smooth = check_int("smooth", smooth, 1)
    f, p = spectra[pass_index]
    info = result.problem.passes[pass_index]
    names = result.problem.channel_names(info)
    plt = _plt()
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    else:
        fig = ax.figure
    m = (f.size // smooth) * smooth
    fs = f[:m].reshape(-1, smooth).mean(axis=1)
    for c, name in enumerate(names):
        ax.semilogy(fs, p[:m, c].reshape(-1, smooth).mean(axis=1), lw=0.9, label=name)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="noise level")
    ax.set(xlabel="frequency (Hz)", ylabel="whitened residual power",
           title=f"pass {pass_index} ({info.speed:g} m/s): residual spectrum")
    ax.legend(fontsize=8)
    return fig
