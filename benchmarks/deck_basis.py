"""Accuracy of truncated bases with the static correction on a 3D deck, against all modes.

The benchmark deck of ``deck_throughput.py`` (5 girders, 30 m, 455 modes) with random EI factors
in [0.7, 1] per member, the full car at 12 m/s in a lane 1 m off centre, a class A two-track road.
Prints a Markdown table of the largest error over the run, relative to the peak, of the vehicle
accelerations and of the deck's acceleration and deflection at three points (midspan on the centre
girder and on the outer girder under the lane, a quarter point between girders), for several basis
sizes at Δt = 1 and 0.5 ms. ``"auto"`` is the last row (the beam's rule: every mode up to 1.5 kHz).

Run: ``python benchmarks/deck_basis.py [--modes 20 30 45 60 90 140 200]``.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import vbijax as vb  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from deck_throughput import FULL_CAR, deck  # noqa: E402

FIELDS = ("vehicle_acceleration", "bridge_acceleration_at_points", "bridge_displacement_at_points")
POINTS = [(15.0, 0.0), (15.0, 4.0), (7.5, 2.0)]


def errors(res, ref):
    """Largest error over the run relative to the peak, worst channel, per field."""
    out = []
    for f in FIELDS:
        a, b = np.asarray(getattr(res, f)), np.asarray(getattr(ref, f))
        out.append(float(np.max(np.max(np.abs(a - b), axis=0) / np.max(np.abs(b), axis=0))))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", type=int, nargs="+", default=[20, 30, 45, 60, 90, 140, 200])
    args = ap.parse_args(argv)
    g, car = deck(), vb.FullCar(**FULL_CAR)
    damaged = g.with_stiffness_factors(1.0 - 0.3 * np.random.default_rng(3).uniform(size=g.n_members))
    road = vb.iso8608_tracks(jax.random.PRNGKey(0), "A", length=80.0, start=-20.0, track_width=2.0)
    freq = np.asarray(g.natural_frequencies())
    print("| Δt | modes kept | highest kept | vehicle acc. | deck acc. | deck deflection |")
    print("|---|---|---|---|---|---|")
    for dt in (1e-3, 5e-4):
        run = dict(speed=12.0, dt=dt, road=road, lane_offset=1.0, saveat=vb.SaveAt(bridge_points=POINTS))
        ref = vb.simulate(damaged, car, n_modes=None, **run)
        for n in [*args.modes, "auto"]:
            res = vb.simulate(damaged, car, n_modes=n, **run)
            kept = res.modal_displacement.shape[1]
            ev, ea, ew = errors(res, ref)
            label = f'"auto" ({kept})' if n == "auto" else str(kept)
            print(f"| {dt * 1e3:g} ms | {label} | {freq[kept - 1]:.0f} Hz | {ev:.1e} | {ea:.1e} | {ew:.1e} |",
                  flush=True)


if __name__ == "__main__":
    main()
