"""How much the seed benchmark's data can say about the damage: a linearised (Fisher) analysis.

The identification benchmark (``identify.py``) fits a 30 % EI loss over
10.0–12.5 m from three noisy passes. This script asks, at the true unknowns,
what any estimator could get from those data, by linearising the model
there: with ``J_d`` and ``J_r`` the Jacobians of the weighted residuals with
respect to the element losses and to the whitened road variables (the
random-walk prior of :class:`inverse.RoadEstimate`, ``½‖ρ‖²``), the
information about the losses is

    road known:    F = J_dᵀ J_d
    road unknown:  S = J_dᵀ J_d − J_dᵀ J_r (J_rᵀ J_r + I)⁻¹ J_rᵀ J_d

(the Schur complement: the road marginalised under its prior). Reported,
for the misfit over 0–8 Hz (what the benchmark uses under the rough road)
and over the whole band:

* the posterior standard deviation of the mean loss over the true zone's
  elements, ``√(wᵀ(F + l2·I)⁻¹w)``, with the default L2 prior (l2 = 25);
* ``½Δχ² = ½ δᵀ F δ`` between the true field and alternatives δ away:
  zones of the same integrated loss (0.75 m) and centre but other widths
  (so other severities), and the best-fitting uniform loss. Alternatives
  within ½Δχ² ≲ 1 of the truth fit the data as well as the truth does, to
  within the noise: no estimator can tell them apart without a prior.

Noise as in the benchmark: 5 % of each channel's RMS on bounce and pitch at
0.5 ms, its level as ``identify`` estimates it on the 1 ms grid. Run:
``python benchmarks/identifiability.py [--speeds 8 10 12] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import identify as bench  # noqa: E402  (the benchmark's bridge, vehicle, road and data)

import inverse  # noqa: E402
import vbijax as vb  # noqa: E402
from inverse._identify import DEFAULT_REGULARISATION, crossing_time  # noqa: E402

DT = 1e-3
N_MODES = 24
ZONE = (10.0, 12.5, 0.3)
WIDTHS = (1.5, 2.0, 3.0, 4.0, 5.0)


def jacobians(model, vehicle, speeds, factors, road_estimate, stations, rho):
    """Per pass: accelerations' Jacobians (n_t, n_dof, n_elements) and (n_t, n_dof, n_road) at the truth."""

    def passes(f, r):
        beam = model.with_stiffness_factors(f)
        road = road_estimate.profile(stations, r)
        return [vb.simulate(beam, vehicle, speed=s, dt=DT, road=road, n_modes=N_MODES,
                            duration=crossing_time(model.length, vehicle, s)).vehicle_acceleration
                for s in speeds]

    jac = jax.jit(jax.jacfwd(passes, argnums=(0, 1)))(factors, rho)
    return [(np.asarray(jd), np.asarray(jr)) for jd, jr in jac]


def weighted_rows(jac, sigma, channels, misfit):
    """Rows of the whitened residual's Jacobian in the misfit's domain (n_rows, n_unknowns)."""
    j = jac[:, channels, :] / sigma[None, :, None]
    cols = [np.asarray(misfit.transform(jnp.asarray(j[:, :, k]), DT)).ravel() for k in range(j.shape[2])]
    return np.stack(cols, axis=1)


def analyse(a, b, true_loss, x, model, l2):
    """Numbers of one (misfit, road) case from the stacked damage rows ``a`` and road rows ``b`` (None: known)."""
    f = a.T @ a
    if b is not None:
        f = f - a.T @ b @ np.linalg.solve(b.T @ b + np.eye(b.shape[1]), b.T @ a)
    lo, hi, sev = ZONE
    w = ((x > lo) & (x < hi)).astype(float)
    w /= w.sum()
    std = float(np.sqrt(w @ np.linalg.solve(f + l2 * np.eye(f.shape[0]), w)))
    centre, integral = 0.5 * (lo + hi), sev * (hi - lo)
    boxes = []
    for width in WIDTHS:
        alt = 1.0 - np.asarray(vb.zone_factors(model, centre - width / 2, centre + width / 2, integral / width))
        d = alt - true_loss
        boxes.append((width, integral / width, 0.5 * float(d @ f @ d)))
    one = np.ones_like(true_loss)
    level = float(one @ f @ true_loss / (one @ f @ one))
    d = level * one - true_loss
    return std, boxes, (level, 0.5 * float(d @ f @ d))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=list(bench.SPEEDS), help="pass speeds (m/s)")
    parser.add_argument("--out", type=Path, default=None, help="folder for identifiability.md")
    args = parser.parse_args(argv)

    fine = vb.Beam.uniform(n_elements=100, **bench.BEAM)
    model = vb.Beam.uniform(n_elements=50, **bench.BEAM)
    vehicle = vb.HalfCar(**bench.VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(2024), "A", length=bench.BEAM["length"] + 14.0, start=-7.0)
    keys = jax.random.split(jax.random.PRNGKey(103), len(args.speeds))
    truth_fine = vb.zone_factors(fine, *ZONE)
    sigmas = [np.asarray(inverse.synthetic_measurement(fine, vehicle, s, 5e-4, factors=truth_fine, road=road,
                                                       noise=0.05, key=k).resample(DT).noise_level())
              for s, k in zip(args.speeds, keys)]
    channels = [vehicle.dof_names.index(c) for c in ("bounce", "pitch")]

    road_estimate = inverse.RoadEstimate(road_class="A")
    stations = road_estimate.stations(model.length, float(np.max(np.asarray(vehicle.offsets()))))
    rho = jnp.asarray(road_estimate.whiten(np.interp(stations, np.asarray(road.x), np.asarray(road.elevation))))
    factors = jnp.asarray(vb.zone_factors(model, *ZONE))
    true_loss = 1.0 - np.asarray(factors)
    x = (np.arange(model.n_elements) + 0.5) * model.length / model.n_elements
    jac = jacobians(model, vehicle, args.speeds, factors, road_estimate, stations, rho)
    l2 = DEFAULT_REGULARISATION.l2

    head = " | ".join(f"{w:g} m at {100 * ZONE[2] * (ZONE[1] - ZONE[0]) / w:.1f} %" for w in WIDTHS)
    lines = [f"Speeds {', '.join(f'{s:g}' for s in args.speeds)} m/s; true zone {ZONE[0]:g}–{ZONE[1]:g} m at "
             f"{100 * ZONE[2]:g} %. ½Δχ² of alternatives (same integrated loss, same centre):", "",
             f"| misfit | road | data | std of zone-mean loss | {head} | best uniform loss |",
             "|---|---|---|---|" + "---|" * len(WIDTHS) + "---|"]
    for label, misfit in (("0–8 Hz", inverse.Misfit("frequency", (0.0, 8.0))), ("time (all)", inverse.Misfit("time"))):
        a = np.concatenate([weighted_rows(jd, s, channels, misfit) for (jd, _), s in zip(jac, sigmas)])
        b = np.concatenate([weighted_rows(jr, s, channels, misfit) for (_, jr), s in zip(jac, sigmas)])
        for known in (True, False):
            std, boxes, (level, uni) = analyse(a, None if known else b, true_loss, x, model, l2)
            cells = " | ".join(f"{d:.2f}" for _, _, d in boxes)
            lines.append(f"| {label} | {'known' if known else 'unknown'} | {a.shape[0]} | {100 * std:.1f} points | "
                         f"{cells} | {100 * level:.1f} %: {uni:.2f} |")
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "identifiability.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
