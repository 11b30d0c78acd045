"""Matplotlib figures of simulated crossings. Each function returns the figure."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg",) and not _interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _interactive() -> bool:
    import sys

    return "ipykernel" in sys.modules


def plot_verification(result, midspan: float, title: str = ""):
    """Bridge midspan acceleration and vehicle body acceleration vs time (seed Fig. 8.4/8.5)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    t = np.asarray(result.t)
    ax1.plot(t, np.asarray(result.bridge_acceleration(midspan)), lw=0.8)
    ax1.set_ylabel("bridge midspan acc. (m/s²)")
    ax1.set_title(f"(a) {title}: acceleration at midspan")
    ax2.plot(t, np.asarray(result.vehicle_acceleration[:, 0]), lw=0.8, color="C1")
    ax2.set_ylabel(f"vehicle {result.dof_names[0]} acc. (m/s²)")
    ax2.set_xlabel("time (s)")
    ax2.set_title("(b) vehicle body acceleration")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return fig
