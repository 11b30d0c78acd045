"""Damage identification across the width of a deck: which girder, and where along it.

The issue's case: a 5-girder, 30 m grillage (girders 2 m apart, transverse
members every 3 m); a 30 % EI loss on an outer girder (y = +4 m) over
10.0–13.0 m; a full car in two lanes (centre lines at y = +2 m and −2 m,
2 m track) at 8, 10 and 12 m/s; one class A two-track road, given. The data
come from a finer grillage (60 elements per girder, every mode, dt = 62.5 µs:
finer in time than the model's own default step, 0.1 ms here, since the full
car's undamped axle hop keeps any phase drift of the integrator to the end of a
record, and data with more of it than the model would be fitted by damage),
low-passed and decimated as a data logger does it (``Measurement.resample``)
to 1 kHz, with a sensor floor of 0.01 m/s² on translations and 0.003 rad/s²
on rotations; the noise levels are estimated from the records. The
identification model has 30 elements per girder, its default basis (one
unknown per girder element), 30 modes with the static correction, and
otherwise the library's defaults.

Target: the damaged girder named (the one with the largest loss) and its zone's
ends within ±1.5 m of the truth. Run: ``python benchmarks/identify_deck.py
[--channels bounce pitch roll] [--healthy] [--starts N] [--model-dt S]`` (``--healthy`` adds the
undamaged deck: its largest loss and damage probability).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import inverse  # noqa: E402
import vbijax as vb  # noqa: E402

DECK = dict(length=30.0, n_girders=5, girder_spacing=2.0, flexural_rigidity=5e9, torsional_rigidity=5e8,
            mass_per_length=4000.0, torsional_inertia=500.0, cross_flexural_rigidity=1e9,
            cross_torsional_rigidity=1e8, cross_spacing=3.0, damping_ratio=0.02)
FULL_CAR = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0,
                rear_distance=3.0, track_width=2.0)
LANES = (2.0, -2.0)
SPEEDS = (8.0, 10.0, 12.0)
ZONE = (4, 10.0, 13.0, 0.3)  # girder, start (m), end (m), EI loss
FLOOR = {"bounce": 0.01, "pitch": 0.003, "roll": 0.003}
FLOOR.update({f"{a}_{s}_axle": 0.01 for a in ("front", "rear") for s in ("left", "right")})
FINE_DT, RATE = 6.25e-5, 1000.0


def records(fine, car, factors, road, channels, key):
    """Per pass (lane by lane, speed by speed): the fine deck's response through the logger, plus the floor."""
    out, keys = [], iter(jax.random.split(key, len(LANES) * len(SPEEDS)))
    for lane in LANES:
        for speed in SPEEDS:
            res = vb.simulate(fine.with_stiffness_factors(factors), car, speed=speed, dt=FINE_DT, road=road,
                              n_modes=None, lane_offset=lane)
            names = list(res.dof_names)
            acc = np.asarray(res.vehicle_acceleration)[:, [names.index(c) for c in channels]]
            logged = inverse.Measurement(speed, FINE_DT, acc, channels, np.ones(len(channels)),
                                         lane_offset=lane).resample(1.0 / RATE)
            sigma = np.array([FLOOR[c] for c in channels])
            noisy = np.asarray(logged.vehicle_acceleration) + sigma * np.asarray(
                jax.random.normal(next(keys), logged.vehicle_acceleration.shape))
            out.append(inverse.Measurement(speed, logged.dt, noisy, channels, None, cutoff=logged.cutoff,
                                           lane_offset=lane))
    return out


def score(result, zone) -> dict:
    """The girder named, the zone found on it against the truth, and the losses elsewhere."""
    loss = 1.0 - result.girder_factors
    named = int(np.argmax(loss.max(axis=1)))
    out = {"time_s": round(result.elapsed, 1), "iterations": result.n_iterations, "converged": result.converged,
           "chi2_per_datum": [round(c, 3) for c in result.chi2_per_datum], "zones": result.zones(),
           "warnings": list(result.warnings), "damage_probability": result.damage_probability(0.1),
           "girder_named": named, "max_loss_per_girder": np.round(loss.max(axis=1), 3).tolist()}
    if zone is None:
        out["ok"] = bool(loss.max() < 0.05)
        return out
    girder, a, b, sev = zone
    x = result.element_centres
    near = [z for z in result.zones() if z[0] == girder and z[2] > a - 1.5 and z[1] < b + 1.5]
    out["located"] = len(near) == 1 and abs(near[0][1] - a) <= 1.5 and abs(near[0][2] - b) <= 1.5
    out["mean_loss_in_zone"] = round(float(loss[girder][(x > a) & (x < b)].mean()), 3)
    others = np.delete(loss, girder, axis=0)
    out["max_loss_other_girders"] = round(float(others.max()), 3)
    out["ok"] = bool(named == girder and out["located"])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--channels", nargs="+", default=["bounce", "pitch", "roll"])
    ap.add_argument("--healthy", action="store_true", help="also identify the undamaged deck")
    ap.add_argument("--starts", type=int, default=None, help="optimiser starts (default: the library's)")
    ap.add_argument("--model-dt", type=float, default=None,
                    help="the identification model's step (s); default: the library's rule (0.1 ms here)")
    args = ap.parse_args(argv)
    fine = vb.Grillage.uniform(n_elements=60, **DECK)
    model = vb.Grillage.uniform(n_elements=30, **DECK)
    car = vb.FullCar(**FULL_CAR)
    road = vb.iso8608_tracks(jax.random.PRNGKey(2024), "A", length=DECK["length"] + 14.0, start=-7.0,
                             track_width=FULL_CAR["track_width"], patch_length=0.25)
    settings = inverse.ModelSettings(dt=args.model_dt, n_modes=30)
    print(f"Machine: {platform.processor() or platform.machine()}, jax {jax.__version__}; channels "
          f"{', '.join(args.channels)}; {len(LANES)} lanes x {len(SPEEDS)} speeds")
    cases = [("damaged", ZONE)] + ([("healthy", None)] if args.healthy else [])
    for i, (name, zone) in enumerate(cases):
        factors = np.ones(fine.n_members) if zone is None else np.asarray(fine.zone_factors(*zone))
        t0 = time.perf_counter()
        data = records(fine, car, factors, road, tuple(args.channels), jax.random.PRNGKey(7 + i))
        t_data = time.perf_counter() - t0
        optimiser = None if args.starts is None else inverse.Optimiser(n_starts=args.starts)
        result = inverse.identify(model, car, data, road, model=settings, optimiser=optimiser, progress=False)
        out = {"data_s": round(t_data, 1), **score(result, zone)}
        print(name, json.dumps(out, default=float), flush=True)


if __name__ == "__main__":
    main()
