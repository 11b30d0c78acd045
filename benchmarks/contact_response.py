"""Identification through the contact-point response against the vehicle's own channels, with the
suspension of the data's vehicle off the model's (the identification page's contact-point table).

The seed case of ``identify.py`` (data from 100 elements at dt 0.5 ms, the
model 50 elements; three passes at 8, 10, 12 m/s; 30 % EI loss over
10.0–12.5 m; smooth road), with every DOF recorded at a sensor floor of
0.01 m/s² (0.003 rad/s² on pitch), given. The data's car has both suspension
stiffnesses scaled by ``--suspension`` factors; the model keeps the nominal
car (no vehicle unknowns), so the scale is model error. Each row is one
``inverse.identify`` with the frequency-domain misfit of either response
(``Misfit(response="vehicle" | "contact")``) and ``discrepancy=None`` (the
contact response has no discrepancy stage). Run:
``python benchmarks/contact_response.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import identify  # noqa: E402
import inverse  # noqa: E402
import vbijax as vb  # noqa: E402

FLOOR = np.array([0.01, 0.003, 0.01, 0.01])  # bounce, pitch (rad/s²), front and rear axle


def records(fine, vehicle, truth, key):
    out = []
    for s, k in zip(identify.SPEEDS, jax.random.split(key, len(identify.SPEEDS))):
        clean = inverse.synthetic_measurement(fine, vehicle, s, 5e-4, factors=truth, channels=None, noise=0.0)
        acc = clean.vehicle_acceleration + FLOOR * np.asarray(jax.random.normal(k, clean.vehicle_acceleration.shape))
        out.append(dataclasses.replace(clean, vehicle_acceleration=acc, noise=FLOOR))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suspension", type=float, nargs="+", default=[1.0, 1.3, 0.7])
    parser.add_argument("--responses", nargs="+", default=["vehicle", "contact"], choices=["vehicle", "contact"])
    args = parser.parse_args(argv)
    fine, model, car, _ = identify.seed_setup()
    truth = vb.zone_factors(fine, *identify.ZONE)
    print("| suspension scale | response | located | zones (start, end, peak) | mean loss in zone | "
          "max loss > 1 m away | χ²/datum per channel (range) | time s |")
    print("|---|---|---|---|---|---|---|---|")
    for scale in args.suspension:
        data_car = dataclasses.replace(car, front_suspension_stiffness=scale * car.front_suspension_stiffness,
                                       rear_suspension_stiffness=scale * car.rear_suspension_stiffness)
        data = records(fine, data_car, truth, jax.random.PRNGKey(7))
        for response in args.responses:
            result = inverse.identify(model, car, data, misfit=inverse.Misfit("frequency", response=response),
                                      discrepancy=None, progress=False)
            s = identify.score(result, model, identify.ZONE)
            chi2 = np.concatenate(result.chi2_per_channel)
            zones = ", ".join(f"({a:.1f}, {b:.1f}, {p:.2f})" for a, b, p in s["zones"]) or "none"
            print(f"| {scale:g} | {response} | {'yes' if s['located'] else 'no'} | {zones} | {s['mean_loss']:.3f} | "
                  f"{s['max_loss_elsewhere']:.3f} | {chi2.min():.3g}–{chi2.max():.3g} | {s['time_s']:.0f} |",
                  flush=True)
            print("  warnings:", json.dumps([w[:90] for w in result.warnings], ensure_ascii=False), flush=True)


if __name__ == "__main__":
    main()
