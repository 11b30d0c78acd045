"""Damage identification quality on the verification half-car bridge (the README's identification table).

Data come from a finer model than the one identified (100 elements and
dt = 0.5 ms for the data, 50 elements and 1 ms for identification): three
passes at 8, 10 and 12 m/s, 5 % Gaussian noise (of each channel's RMS) on
bounce and pitch, noise level estimated from the records; the misfit is in
the time domain on the smooth road and over 0–8 Hz under a rough road
(``--road-band``). Cases:

* ``damaged``: a 30 % EI loss over 10.0–12.5 m, smooth road;
* ``healthy``: no damage, smooth road;
* ``road_known``: the damaged bridge under a class A road that is given;
* ``road_unknown``: the same road, estimated jointly (``inverse.RoadEstimate``);
* ``vehicle_off``: smooth road, the identification's vehicle masses and
  stiffnesses off by up to ±10 %, estimated jointly;
* ``coverage``: 20 random zones (location, length 1.5–4 m, loss 10–40 %):
  how often the 90 % interval holds the true factor;
* the campaign cases (``campaign.py``): logger-sampled records of a finer
  model at a fixed sensor floor, identified with the library's defaults
  (``campaign_<name>``, ``false_alarms``, ``campaign_coverage``).

A zone is *located* when its ends lie within ±1 m of the true ends; its
severity is reported both as the run's peak loss and as the mean loss over
the true zone's elements. Run: ``python benchmarks/identify.py --out DIR``
(writes ``identify.md`` and one figure per case). ``--speeds`` changes the
passes; ``--posterior N`` also draws N samples per chain from each case's
posterior (:func:`inverse.sample_posterior`) and reports their 90 %
intervals' coverage and the zone's mean loss (mean and 90 % interval).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import campaign  # noqa: E402
import inverse  # noqa: E402
import vbijax as vb  # noqa: E402

BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)
VEHICLE = dict(
    body_mass=12404.0, pitch_inertia=172160.0, front_axle_mass=725.4, rear_axle_mass=725.4,
    front_suspension_stiffness=727812.0, rear_suspension_stiffness=1969034.0,
    front_tyre_stiffness=1972900.0, rear_tyre_stiffness=4735000.0, front_distance=3.0, rear_distance=3.0,
)
SPEEDS = (8.0, 10.0, 12.0)
ESTIMATED = ("body_mass", "pitch_inertia", "front_axle_mass", "rear_axle_mass", "front_suspension_stiffness",
             "rear_suspension_stiffness", "front_tyre_stiffness", "rear_tyre_stiffness")


#: The cases, in the order that gives each its noise key (:func:`case_key`).
CASES = ("damaged", "healthy", "road_known", "road_unknown", "vehicle_off")
#: The true zone of the damaged cases: start (m), end (m), EI loss.
ZONE = (10.0, 12.5, 0.3)


def case_key(name):
    """The ``jax.random`` key of a case's measurement noise."""
    return jax.random.PRNGKey(100 + CASES.index(name))


def seed_setup():
    """The data's beam (100 elements), the identification beam (50), the vehicle and the class A road."""
    fine = vb.Beam.uniform(n_elements=100, **BEAM)
    model = vb.Beam.uniform(n_elements=50, **BEAM)
    road = vb.iso8608(jax.random.PRNGKey(2024), "A", length=BEAM["length"] + 14.0, start=-7.0)
    return fine, model, vb.HalfCar(**VEHICLE), road


def measurements(fine, vehicle, factors, road, key, speeds=SPEEDS):
    keys = jax.random.split(key, len(speeds))
    return [inverse.synthetic_measurement(fine, vehicle, s, 5e-4, factors=factors, road=road, noise=0.05, key=k)
            for s, k in zip(speeds, keys)]


def score(result, model, zone):
    """Metrics of one identification against the true zone (start, end, loss) or None."""
    true = np.ones(model.n_elements) if zone is None else np.asarray(vb.zone_factors(model, *zone))
    zones = result.zones()
    x = result.element_centres
    out = {"time_s": result.elapsed, "iterations": result.n_iterations, "converged": result.converged,
           "chi2_per_datum": [round(c, 3) for c in result.chi2_per_datum], "zones": zones,
           "coverage": float(np.mean(result.covers(true))), "coverage_split": campaign.coverage_split(result, true)}
    loss = result.loss
    if zone is None:
        out["ok"] = not zones
        out["max_loss"] = float(loss.max())
        # Within 2 m of a support: where a truncated basis without the static correction fits spurious losses.
        ends = (x < 2.0) | (x > float(model.length) - 2.0)
        out["max_loss_at_supports"] = float(loss[ends].max())
        return out
    a, b, sev = zone
    inside = (x > a) & (x < b)
    near = [z for z in zones if z[1] > a - 1.0 and z[0] < b + 1.0]
    out["located"] = len(near) == 1 and abs(near[0][0] - a) <= 1.0 and abs(near[0][1] - b) <= 1.0
    out["peak_loss"] = near[0][2] if near else 0.0
    out["mean_loss"] = float(loss[inside].mean())
    # "Elsewhere": more than 1 m from the true zone.
    far = (x < a - 1.0) | (x > b + 1.0)
    out["max_loss_elsewhere"] = float(loss[far].max())
    out["ok"] = bool(out["located"] and abs(out["mean_loss"] - sev) <= 0.05 and out["max_loss_elsewhere"] <= 0.05)
    return out


def run_case(name, fine, model, vehicle, zone, road, *, road_estimate=False, vehicle_off=None, key, outdir,
             options=None, speeds=SPEEDS, posterior=0):
    truth = None if zone is None else vb.zone_factors(fine, *zone)
    data = measurements(fine, vehicle, truth, road, key, speeds)
    kwargs = dict(options or {})
    ident_vehicle = vehicle
    if vehicle_off is not None:
        ident_vehicle = vb.HalfCar(**{**VEHICLE, **{k: VEHICLE[k] * f for k, f in vehicle_off.items()}})
        kwargs["vehicle_estimate"] = inverse.VehicleEstimate(ESTIMATED)
    ident_road = inverse.RoadEstimate(road_class="A") if road_estimate else road
    result = inverse.identify(model, ident_vehicle, data, ident_road, progress=False, **kwargs)
    out = score(result, model, zone)
    if vehicle_off is not None:
        est = result.vehicle_estimates[0]
        out["vehicle_rel_error_nominal"] = max(abs(f - 1.0) / f for f in vehicle_off.values())
        out["vehicle_rel_error_estimated"] = max(abs(est[k][0] / VEHICLE[k] - 1.0) for k in ESTIMATED)
    true_f = np.ones(model.n_elements) if zone is None else np.asarray(vb.zone_factors(model, *zone))
    draws = None
    if posterior:
        t0 = time.perf_counter()
        draws = inverse.sample_posterior(result, n_samples=posterior, n_warmup=posterior // 2, key=key,
                                         progress=False)
        post = {"time_s": time.perf_counter() - t0, "coverage": float(np.mean(draws.covers(true_f))),
                "max_rhat": float(np.max(draws.rhat)), "divergences": draws.divergences.tolist(),
                "mean_steps": draws.mean_steps.tolist(), "step_size": draws.step_size.tolist()}
        if zone is not None:
            m = draws.mean_loss(zone[0], zone[1])
            post["zone_mean_loss"] = [float(np.mean(m)), *np.quantile(m, [0.05, 0.95]).tolist()]
        out["posterior"] = post
    if outdir is not None:
        fig = inverse.plot_identification(result, true_f, title=name, posterior=draws)
        fig.savefig(outdir / f"identify_{name}.png", dpi=90)
    print(name, json.dumps(out, default=float), flush=True)
    return out


def run_campaign(args, fine, model, vehicle, rng) -> dict:
    """The campaign cases that ``--only`` selects (all by default): ``{"cases", "false_alarms", "coverage"}``."""
    def wanted(name):
        return not args.only or name in args.only

    out = {"cases": {}}
    for j, (name, spec) in enumerate(campaign.CAMPAIGN.items()):
        if not wanted(f"campaign_{name}") and not (name == "healthy_unknown" and wanted("false_alarms")):
            continue
        r, clean = campaign.run_campaign_case(name, spec, fine, model, vehicle, ZONE, tuple(args.speeds), score,
                                              args.out, jax.random.PRNGKey(300 + j))
        out["cases"][name] = r
        if name == "healthy_unknown" and args.false_alarms and wanted("false_alarms"):
            out["false_alarms"] = campaign.false_alarms(fine, model, vehicle, clean, spec, args.false_alarms, score)
    if args.campaign_coverage and wanted("campaign_coverage"):
        out["coverage"] = campaign.coverage(fine, model, vehicle, tuple(args.speeds), args.campaign_coverage, rng)
    return out


def campaign_lines(camp: dict) -> list:
    lines = ["", *campaign.table(camp["cases"])] if camp["cases"] else []
    if "false_alarms" in camp:
        fa = camp["false_alarms"]
        p = [r["damage_probability"] for r in fa["runs"]]
        lines.append(f"\nFalse alarms on the healthy bridge (road unknown, all four channels): {fa['alarms']} of "
                     f"{fa['n']} noise realisations (a zone above the threshold or P(damage > 10 %) ≥ 0.05); "
                     f"P(damage) {min(p):.3f}–{max(p):.3f}, max loss "
                     f"{100 * max(r['max_loss'] for r in fa['runs']):.1f} %.")
    if "coverage" in camp:
        c = camp["coverage"]
        lines.append(f"\nCampaign data, 90 % interval coverage over {len(c)} random zones: "
                     f"{campaign.pooled_coverage(c)}.")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for identify.md and the figures")
    parser.add_argument("--coverage-cases", type=int, default=20)
    parser.add_argument("--only", nargs="*", default=None, help="case names to run")
    parser.add_argument("--road-band", type=float, nargs=2, default=(0.0, 8.0), metavar=("F_LOW", "F_HIGH"),
                        help="frequency band (Hz) of the misfit in the road cases (default 0–8 Hz: bridge mode 1 "
                             "and the body modes, without the road-excited axle-hop resonances that the 1 ms model "
                             "damps numerically more than the 0.5 ms data); 0 0 for the time domain")
    parser.add_argument("--speeds", type=float, nargs="+", default=list(SPEEDS),
                        help="pass speeds (m/s), one pass each (default 8 10 12)")
    parser.add_argument("--posterior", type=int, default=0, metavar="N",
                        help="also draw N samples per chain (2 chains, N/2 warm-up steps) from each case's posterior "
                             "with inverse.sample_posterior (needs blackjax)")
    parser.add_argument("--false-alarms", type=int, default=20, metavar="N",
                        help="noise realisations of the healthy campaign case for its false-alarm rate")
    parser.add_argument("--campaign-coverage", type=int, default=20, metavar="N",
                        help="random zones for the campaign's interval coverage")
    parser.add_argument("--n-modes", default="auto",
                        help="bridge modes of the identification model: auto (default, the library's rule with the "
                             "static correction), a number, or 0 for all")
    args = parser.parse_args(argv)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    fine, model, vehicle, road = seed_setup()
    zone = ZONE
    rng = np.random.default_rng(0)
    off = {k: float(f) for k, f in zip(ESTIMATED, rng.choice([-1.0, 1.0], len(ESTIMATED))
                                           * rng.uniform(0.05, 0.10, len(ESTIMATED)) + 1.0)}
    cases = {
        "damaged": dict(zone=zone, road=None),
        "healthy": dict(zone=None, road=None),
        "road_known": dict(zone=zone, road=road),
        "road_unknown": dict(zone=zone, road=road, road_estimate=True),
        "vehicle_off": dict(zone=zone, road=None, vehicle_off=off),
    }
    n_modes = "auto" if args.n_modes == "auto" else (int(args.n_modes) or None)
    options = {"model": inverse.ModelSettings(dt=1e-3, n_modes=n_modes)}
    results = {}
    t0 = time.perf_counter()
    assert tuple(cases) == CASES
    for name, spec in cases.items():
        if args.only and name not in args.only:
            continue
        extra = {}
        if spec["road"] is not None and args.road_band[1] > 0:
            extra = {"misfit": inverse.Misfit("frequency", tuple(args.road_band))}
        results[name] = run_case(name, fine, model, vehicle, key=case_key(name), outdir=args.out,
                                 options={**options, **extra}, speeds=tuple(args.speeds), posterior=args.posterior, **spec)
    covers = []
    if args.coverage_cases and (not args.only or "coverage" in args.only):
        for j in range(args.coverage_cases):
            length = rng.uniform(1.5, 4.0)
            start = rng.uniform(1.0, BEAM["length"] - 1.0 - length)
            z = (start, start + length, rng.uniform(0.1, 0.4))
            r = run_case(f"coverage_{j:02d}", fine, model, vehicle, z, None, key=jax.random.PRNGKey(1000 + j),
                         outdir=None, options=options, speeds=tuple(args.speeds))
            covers.append(r["coverage_split"])
        results["coverage"] = {"mean": float(np.mean([c["all"] for c in covers])), "per_case": covers}
    camp = run_campaign(args, fine, model, vehicle, rng)
    lines = ["| case | reached | located (±1 m) | mean loss in zone | peak loss | max loss elsewhere | χ²/datum "
             "| time (s) |", "|---|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        if name in ("coverage", "campaign"):
            continue
        if "located" in r:
            lines.append(f"| {name} | {'yes' if r['ok'] else 'no'} | {'yes' if r['located'] else 'no'} | "
                         f"{100 * r['mean_loss']:.1f} % (true 30 %) | {100 * r['peak_loss']:.1f} % | "
                         f"{100 * r['max_loss_elsewhere']:.1f} % | {', '.join(f'{c:.2f}' for c in r['chi2_per_datum'])}"
                         f" | {r['time_s']:.0f} |")
        else:
            lines.append(f"| {name} | {'yes' if r['ok'] else 'no'} | zones: {len(r['zones'])} | — | "
                         f"{100 * r['max_loss']:.1f} % (max) | — | "
                         f"{', '.join(f'{c:.2f}' for c in r['chi2_per_datum'])} | {r['time_s']:.0f} |")
    if "vehicle_off" in results:
        r = results["vehicle_off"]
        lines.append(f"\nvehicle_off: largest parameter error {100 * r['vehicle_rel_error_nominal']:.1f} % nominal, "
                     f"{100 * r['vehicle_rel_error_estimated']:.1f} % estimated.")
    for name, r in results.items():
        p = r.get("posterior") if isinstance(r, dict) else None
        if p:
            zone_text = ""
            if "zone_mean_loss" in p:
                m, lo, hi = (100 * v for v in p["zone_mean_loss"])
                zone_text = f"mean loss over the true zone {m:.1f} % (90 %: {lo:.1f}–{hi:.1f} %), "
            lines.append(f"\n{name}, posterior draws: {zone_text}{100 * p['coverage']:.0f} % of the elements' true "
                         f"factors inside their 90 % intervals, max split-R̂ {p['max_rhat']:.3f}, divergences "
                         f"{sum(p['divergences'])}, {np.mean(p['mean_steps']):.0f} leapfrog steps per draw, "
                         f"{p['time_s']:.0f} s.")
    if covers:
        lines.append(f"\n90 % interval coverage over {len(covers)} random zones: {campaign.pooled_coverage(covers)}.")
    lines += campaign_lines(camp)
    results["campaign"] = camp
    lines.append(f"\nTotal {time.perf_counter() - t0:.0f} s.")
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        (args.out / "identify.md").write_text(text + "\n")
        (args.out / "identify.json").write_text(json.dumps(results, default=float, indent=1))


if __name__ == "__main__":
    main()
