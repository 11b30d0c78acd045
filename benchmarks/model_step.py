"""The identification model's time-discretisation error under a rough road, plain and extrapolated (the
identification page's model-step table).

Data: the campaign's bridge, car and class A road (``campaign.py``), one pass
at 10 m/s simulated by the 100-element model at ``--truth-dt`` (every mode),
logged at 1 kHz without noise, the true damage (30 % over 10.0–12.5 m).
The 50-element identification model (default basis), given the true road
and damage, is compared with it at steps of 1, 0.5 and 0.25 ms, alone and
with Richardson's extrapolation (``inverse.ModelSettings(extrapolate=True)``:
runs at dt and 2·dt). Each row: χ²/datum of the noise-free misfit against the
campaign's sensor floor (0.01 m/s², 0.003 rad/s² on pitch), per channel, and
the rear axle's share of it below 20 Hz. A second table: the extrapolated
model (0.5 and 1 ms) under the true road's least-squares fit on stations
every ``--road-stations`` m, linear between them (``inverse.RoadEstimate``'s
representation): how finely an estimated road must resolve the road for the
axle channels. Run: ``python benchmarks/model_step.py``.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import campaign  # noqa: E402
import identify  # noqa: E402
import inverse  # noqa: E402
import vbijax as vb  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truth-dt", type=float, default=6.25e-5, help="step of the data's model (s)")
    parser.add_argument("--road-stations", type=float, nargs="*", default=[0.25, 0.125, 0.0625],
                        help="station spacings (m) of the road table")
    args = parser.parse_args(argv)
    campaign.FINE_DT = args.truth_dt
    fine, model, car, _ = identify.seed_setup()
    road = campaign.campaign_road()
    logged = campaign.clean_records(fine, car, vb.zone_factors(fine, *identify.ZONE), road, (10.0,), 1000.0,
                                    campaign.ALL)
    floor = np.array([campaign.FLOOR[c] for c in campaign.ALL])
    records = [dataclasses.replace(m, noise=floor) for m in logged]
    at_truth = {"damage": 1.0 - np.asarray(vb.zone_factors(model, *identify.ZONE))}
    print(f"data: 100 elements at dt = {args.truth_dt:g} s, every mode; model: 50 elements, default basis")
    print("| model | " + " | ".join(campaign.ALL) + " | rear axle below 20 Hz |")
    print("|---|" + "---|" * (len(campaign.ALL) + 1))
    for extrapolate in (False, True):
        for dt in (1e-3, 5e-4, 2.5e-4):
            if extrapolate and dt == 1e-3:
                continue  # 2·dt = 2 ms does not divide the 1 ms records
            settings = inverse.ModelSettings(dt=dt, extrapolate=extrapolate)
            problem = inverse.build_problem(model, car, records, road, model=settings)
            block = np.asarray(problem.residual_blocks(at_truth)[0])
            f = np.fft.rfftfreq(block.shape[0], problem.dt * problem.passes[0].stride)
            p = np.abs(np.fft.rfft(block, axis=0)) ** 2
            low = float(np.sum(p[f < 20.0, 3]) / np.sum(p[:, 3]))
            name = f"Richardson, {dt * 1e3:g} and {2 * dt * 1e3:g} ms" if extrapolate else f"dt = {dt * 1e3:g} ms"
            chi2 = np.mean(block**2, axis=0)
            print(f"| {name} | " + " | ".join(f"{c:.3g}" for c in chi2) + f" | {100 * low:.1f} % |", flush=True)
    road_table(args.road_stations, model, car, records, road, at_truth)


def road_table(spacings, model, car, records, road, at_truth):
    """χ²/datum at the true damage under the true road's least-squares fit at each station spacing (m)."""
    print("\n| road stations | fit RMS (m) | " + " | ".join(campaign.ALL) + " |")
    print("|---|---|" + "---|" * len(campaign.ALL))
    settings = inverse.ModelSettings(dt=5e-4, extrapolate=True)
    offset = float(np.max(np.asarray(car.offsets())))
    x, z = np.asarray(road.x), np.asarray(road.elevation)
    for spacing in spacings:
        stations = inverse.RoadEstimate(spacing=spacing).stations(float(model.length), offset)
        grid = np.linspace(stations[0], stations[-1], 16 * (stations.size - 1) + 1)
        basis = np.stack([np.interp(grid, stations, e) for e in np.eye(stations.size)], axis=1)
        target = np.interp(grid, x, z)
        fit = basis @ np.linalg.lstsq(basis, target, rcond=None)[0]
        problem = inverse.build_problem(model, car, records, vb.Profile(grid, fit), model=settings)
        chi2 = np.mean(np.asarray(problem.residual_blocks(at_truth)[0]) ** 2, axis=0)
        rms = float(np.sqrt(np.mean((fit - target) ** 2)))
        print(f"| {spacing:g} m | {rms:.2g} | " + " | ".join(f"{c:.3g}" for c in chi2) + " |", flush=True)


if __name__ == "__main__":
    main()
