"""Identification on data as a drive-by campaign gives them (the campaign cases of ``identify.py``).

The data: the seed half car over the verification bridge, simulated by a finer
model than the one identified (100 elements, every mode, dt = 62.5 µs: finer
in time than any model step, whose dt² error would otherwise partly cancel
against the data's own) under one class A road (G_d = 16e-6 m³, seen through
a 0.25 m tyre patch), low-passed and decimated as a data logger does it
(``inverse.Measurement.resample``: a zero-phase windowed-sinc anti-alias filter
at the record's Nyquist frequency),
then a sensor floor added at the record rate: σ = 0.01 m/s² on translations and
0.003 rad/s² on pitch. Passes at 8, 10 and 12 m/s; the true damage is a 30 %
EI loss over 10.0–12.5 m. The noise level is estimated from the records; the
identification runs with the library's defaults (model step by the phase-drift
rule, the default basis, the model discrepancy), road given or estimated.

Cases (``CAMPAIGN``): road given at 1 kHz and at 500 Hz (bounce and pitch),
road unknown at 1 kHz with all four channels and with bounce and pitch, the
healthy bridge with the road unknown (all four channels; its damage
probability, and the false alarms over ``--false-alarms`` noise realisations),
and the coverage of the 90 % intervals over random zones with the road given.
"""

from __future__ import annotations

import json
import time

import jax
import numpy as np

import inverse
import vbijax as vb

FLOOR = {"bounce": 0.01, "pitch": 0.003, "front_axle": 0.01, "rear_axle": 0.01}
FINE_DT = 6.25e-5
PATCH = 0.25
ALL = ("bounce", "pitch", "front_axle", "rear_axle")
CAMPAIGN = {
    "given_1khz": dict(rate=1000.0, channels=("bounce", "pitch"), road_unknown=False, damaged=True),
    "given_500hz": dict(rate=500.0, channels=("bounce", "pitch"), road_unknown=False, damaged=True),
    "unknown_1khz_all": dict(rate=1000.0, channels=ALL, road_unknown=True, damaged=True),
    "unknown_1khz_bp": dict(rate=1000.0, channels=("bounce", "pitch"), road_unknown=True, damaged=True),
    "healthy_unknown": dict(rate=1000.0, channels=ALL, road_unknown=True, damaged=False),
}
DECISION_THRESHOLD = 0.1


def campaign_road():
    """The campaign's class A road through the tyre patch."""
    return vb.iso8608(jax.random.PRNGKey(2024), "A", length=21.3 + 14.0, start=-7.0, patch_length=PATCH)


def clean_records(fine, vehicle, factors, road, speeds, rate, channels):
    """Per pass: the fine model's accelerations through the logger, noise-free, as (t, acc, cutoff)."""
    beam = fine if factors is None else fine.with_stiffness_factors(factors)
    out = []
    for s in speeds:
        res = vb.simulate(beam, vehicle, speed=s, dt=FINE_DT, road=road, n_modes=None)
        names = list(res.dof_names)
        acc = np.asarray(res.vehicle_acceleration)[:, [names.index(c) for c in channels]]
        logged = inverse.Measurement(s, FINE_DT, acc, channels, np.ones(len(channels))).resample(1.0 / rate)
        out.append(logged)
    return out


def with_floor(clean, key):
    """The logged records with the sensor floor added at the record rate (levels left to be estimated)."""
    out = []
    for m, k in zip(clean, jax.random.split(key, len(clean))):
        sigma = np.array([FLOOR[c] for c in m.channels])
        noise = np.asarray(jax.random.normal(k, m.vehicle_acceleration.shape))
        acc = np.asarray(m.vehicle_acceleration) + sigma * noise
        out.append(inverse.Measurement(m.speed, m.dt, acc, m.channels, None, cutoff=m.cutoff))
    return out


def noise_ratio(records):
    """Per pass and channel: the estimated noise level over the true floor."""
    return [np.round(m.noise_level() / np.array([FLOOR[c] for c in m.channels]), 3).tolist() for m in records]


def identify_records(model, vehicle, records, road, road_unknown):
    ident_road = inverse.RoadEstimate(road_class="A") if road_unknown else road
    return inverse.identify(model, vehicle, records, ident_road, progress=False)


def run_campaign_case(name, spec, fine, model, vehicle, zone, speeds, score, outdir, key):
    """One campaign case: its score (``identify.score``) with the decision and the fit's diagnostics."""
    truth = vb.zone_factors(fine, *zone) if spec["damaged"] else None
    road = campaign_road()
    clean = clean_records(fine, vehicle, truth, road, speeds, spec["rate"], spec["channels"])
    records = with_floor(clean, key)
    result = identify_records(model, vehicle, records, road, spec["road_unknown"])
    out = score(result, model, zone if spec["damaged"] else None)
    out.update(case_details(result, records))
    # The targets: χ²/datum ≤ 1.5 and the time on top of the zone's; healthy: no loss ≥ 5 %, P < 0.05.
    limit = 120.0 if spec["road_unknown"] else 60.0
    if spec["damaged"]:
        out["ok"] = bool(out["ok"] and max(out["chi2_per_datum"]) <= 1.5 and out["time_s"] < limit)
    else:
        out["ok"] = bool(out["max_loss"] < 0.05 and out["damage_probability"] < 0.05)
    if outdir is not None:
        true_f = np.asarray(vb.zone_factors(model, *zone)) if spec["damaged"] else np.ones(model.n_elements)
        inverse.plot_identification(result, true_f, title=name).savefig(outdir / f"campaign_{name}.png", dpi=90)
    print(f"campaign {name}", json.dumps(out, default=float), flush=True)
    return out, clean


def case_details(result, records) -> dict:
    """The decision, the noise estimate, χ² against the noise alone, the discrepancy and the warnings."""
    disc = result.discrepancy
    return {
        "damage_probability": result.damage_probability(DECISION_THRESHOLD),
        "noise_estimate_over_floor": noise_ratio(records),
        "chi2_noise_alone": None if result.chi2_noise_per_channel is None
        else [np.round(c, 2).tolist() for c in result.chi2_noise_per_channel],
        "discrepancy_rms": None if disc is None else {c: disc.rms(c) for c in disc.channels},
        "model_dt": result.problem.dt, "model_extrapolated": result.problem.extrapolate,
        "warnings": list(result.warnings),
    }


def false_alarms(fine, model, vehicle, clean, spec, n, score):
    """Healthy data, ``n`` noise realisations: how many identify damage (a zone, or P(damage) ≥ 0.05)."""
    road = campaign_road()
    rows = []
    for j in range(n):
        t0 = time.perf_counter()
        result = identify_records(model, vehicle, with_floor(clean, jax.random.PRNGKey(5000 + j)), road,
                                  spec["road_unknown"])
        p = result.damage_probability(DECISION_THRESHOLD)
        rows.append({"zones": result.zones(), "max_loss": float(result.loss.max()), "damage_probability": p,
                     "alarm": bool(result.zones()) or p >= 0.05, "time_s": time.perf_counter() - t0})
        print(f"false alarm run {j}", json.dumps(rows[-1], default=float), flush=True)
    return {"n": n, "alarms": sum(r["alarm"] for r in rows), "runs": rows}


def coverage_split(result, truth) -> dict:
    """``{"all", "damaged", "healthy", "n_damaged"}``: the fraction of elements whose interval holds the true
    factor (``truth``, (n_elements,)), over all, over those a zone reaches (true factor < 1) and over the rest."""
    held, damaged = result.covers(truth), truth < 1.0 - 1e-12
    return {"all": float(np.mean(held)), "damaged": float(np.mean(held[damaged])) if damaged.any() else float("nan"),
            "healthy": float(np.mean(held[~damaged])), "n_damaged": int(damaged.sum())}


def pooled_coverage(cases: list) -> str:
    """One sentence of ``coverage_split`` results pooled over cases: all elements (and the per-case range),
    the zones' elements and the healthy ones."""
    per_case = [100 * r["all"] for r in cases]
    n_dmg = sum(r["n_damaged"] for r in cases)
    damaged = 100 * sum(r["damaged"] * r["n_damaged"] for r in cases if r["n_damaged"]) / n_dmg
    healthy = 100 * np.mean([r["healthy"] for r in cases])
    return (f"{np.mean(per_case):.1f} % of elements (per case {min(per_case):.0f}–{max(per_case):.0f} %); "
            f"{damaged:.1f} % of the {n_dmg} elements the zones reach, {healthy:.1f} % of the healthy ones")


def coverage(fine, model, vehicle, speeds, n, rng):
    """90 % interval coverage over ``n`` random zones, campaign data (road given, 1 kHz, bounce and pitch).

    Per case: ``{"all", "damaged", "healthy"}``, the fraction of the model's elements whose interval holds
    the true factor, over all elements, over those the zone reaches (true factor < 1) and over the rest.
    A healthy element's interval reaches the bound 1 wherever its estimate lies within z·σ of it, so the
    healthy elements are covered almost always and the damaged ones tell the intervals' calibration.
    """
    spec = CAMPAIGN["given_1khz"]
    road = campaign_road()
    out = []
    for j in range(n):
        length = rng.uniform(1.5, 4.0)
        start = rng.uniform(1.0, 21.3 - 1.0 - length)
        z = (start, start + length, rng.uniform(0.1, 0.4))
        clean = clean_records(fine, vehicle, vb.zone_factors(fine, *z), road, speeds, spec["rate"], spec["channels"])
        result = identify_records(model, vehicle, with_floor(clean, jax.random.PRNGKey(7000 + j)), road, False)
        out.append(coverage_split(result, np.asarray(vb.zone_factors(model, *z))))
        print(f"campaign coverage {j}", json.dumps({"zone": z, **out[-1]}), flush=True)
    return out


def table(results: dict) -> list:
    """Markdown lines of the campaign cases."""
    lines = ["| campaign case | reached | located (±1 m) | mean loss in zone | max loss elsewhere | P(damage > 10 %) "
             "| χ²/datum per pass | χ²/datum, noise alone (max) | time (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        chi2_noise = "—" if r["chi2_noise_alone"] is None else f"{max(max(c) for c in r['chi2_noise_alone']):.2f}"
        chi2 = ", ".join(f"{c:.2f}" for c in r["chi2_per_datum"])
        if "located" in r:
            lines.append(f"| {name} | {'yes' if r['ok'] else 'no'} | {'yes' if r['located'] else 'no'} | "
                         f"{100 * r['mean_loss']:.1f} % | {100 * r['max_loss_elsewhere']:.1f} % | "
                         f"{r['damage_probability']:.3f} | {chi2} | {chi2_noise} | {r['time_s']:.0f} |")
        else:
            lines.append(f"| {name} | {'yes' if r['ok'] else 'no'} | zones: {len(r['zones'])} | — | "
                         f"{100 * r['max_loss']:.1f} % (max) | {r['damage_probability']:.3f} | {chi2} | "
                         f"{chi2_noise} | {r['time_s']:.0f} |")
    return lines
