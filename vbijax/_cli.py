"""The ``vbijax`` console script: ``verify``, ``simulate``, ``sweep``, ``identify``, ``plot``.

Every user mistake (a bad scenario, a missing file, a wrong option) ends in
one line on stderr, ``vbijax COMMAND: error: ...``, and exit status 2; no
Python traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import warnings
from pathlib import Path

_EPILOG_SCENARIO = "Scenario keys, units and defaults: docs/scenario-files.md; examples: examples/*.toml."
#: The store attribute in which ``vbijax sweep`` keeps the crossings' labels (location, severity, speed,
#: seed; read back by ``vbijax plot STORE/``).
_SWEEP_LABELS = "vbijax.sweep-labels"


_OUT_OF_MEMORY = ("out of memory; increase dt, shorten the run, use fewer elements or n_modes (a sweep: a "
                  "smaller --chunk-size)")


class _UserError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage goes to --help, not to every mistake)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _option(convert, ok, not_parsed: str, out_of_range: str):
    """An argparse ``type``: ``convert(text)`` that must satisfy ``ok``.

    The messages are formatted with ``text`` (the option's text) and ``x``
    (the converted value).
    """

    def parse(text: str):
        try:
            x = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(not_parsed.format(text=text, x=None)) from None
        if not ok(x):
            raise argparse.ArgumentTypeError(out_of_range.format(text=text, x=x))
        return x

    return parse


def _positive_float(unit: str):
    return _option(float, lambda x: 0 < x < math.inf, f"must be a number ({unit}), got {{text!r}}",
                   f"must be finite and > 0 ({unit}), got {{text!r}}")


def _int_at_least(lo: int):
    return _option(int, lambda n: n >= lo, f"must be an integer >= {lo}, got {{text!r}}",
                   f"must be an integer >= {lo}, got {{x}}")


_finite_float = _option(float, math.isfinite, "must be a number (m), got {text!r}", "must be finite (m), got {text!r}")
_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)
_fraction = _option(float, lambda x: 0.0 < x < 1.0, "must be a number in (0, 1), got {text!r}",
                    "must be a number in (0, 1), got {text!r}")
_dpi = _option(int, lambda n: 10 <= n <= 1200, "must be an integer (dots per inch), got {text!r}",
               "must be in [10, 1200] dots per inch, got {x}")
_worker_count = _option(int, lambda n: n >= 1, "must be 'auto' or an integer >= 1, got {text!r}",
                        "must be 'auto' or an integer >= 1, got {x}")


def _workers(text: str):
    """``--workers``: ``auto`` or an integer >= 1."""
    return text if text == "auto" else _worker_count(text)


def _parser() -> argparse.ArgumentParser:
    """The ``vbijax`` command line: one subcommand per job."""
    p = _Parser(prog="vbijax", description="Differentiable vehicle–bridge interaction simulator.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_verify_parser, _simulate_parser, _sweep_parser, _identify_parser, _plot_parser):
        add(sub)
    return p


def _verify_parser(sub) -> None:
    """``vbijax verify``: the two verification cases of Abuodeh & Redmond."""
    ver = sub.add_parser("verify", help="rerun Abuodeh & Redmond's quarter-car and half-car verification cases",
                         description="Rerun Abuodeh & Redmond's two verification cases; write fig_8_4.png, fig_8_5.png "
                                     "and verification.md (frequencies in Hz, DFT peaks in Hz and m/s²).")
    ver.add_argument("--out", type=Path, default=Path("verify_out"), help="output directory (default: verify_out)")


def _simulate_parser(sub) -> None:
    """``vbijax simulate``: one scenario file into a result file."""
    sim = sub.add_parser(
        "simulate", help="simulate a scenario file (TOML) and write a result file (NPZ)",
        description="Simulate the crossing described by SCENARIO (TOML) and write every output array, the "
                    "bridge response at the output points and the full scenario as metadata to OUT (.npz). "
                    "Prints peak responses (SI units) on stdout.",
        epilog=_EPILOG_SCENARIO)
    sim.add_argument("scenario", type=Path, metavar="SCENARIO.toml", help="scenario file (TOML)")
    sim.add_argument("-o", "--output", type=Path, metavar="OUT.npz",
                     help="result file to write (.npz); required unless --check")
    sim.add_argument("--csv", type=Path, metavar="OUT.csv",
                     help="also write the time histories as CSV (t in s, forces N, displacements m, "
                          "velocities m/s, accelerations m/s²); outputs.csv = true in the scenario writes "
                          "OUT.csv next to OUT.npz")
    sim.add_argument("--points", type=_finite_float, nargs="+", metavar="X",
                     help="bridge positions (m from the left support) whose response is stored and reported; "
                          "overrides outputs.points")
    sim.add_argument("--check", action="store_true",
                     help="validate the scenario and print what would run (steps, memory in MiB); simulate nothing")
    sim.add_argument("-q", "--quiet", action="store_true", help="no progress messages on stderr")


def _sweep_parser(sub) -> None:
    """``vbijax sweep``: a sweep file into a resumable store."""
    swe = sub.add_parser(
        "sweep", help="run a damage sweep file (TOML) into a resumable store (directory)",
        description="Run the crossings of SWEEP (a scenario file with a [sweep] table: damage zone locations in m "
                    "x severities as EI loss, speeds in m/s, road seeds) with vbijax.sweep into the store STORE "
                    "(a zarr directory; an interrupted sweep resumes where it stopped), with each crossing's "
                    "location, severity, speed and seed in its attribute " + repr(_SWEEP_LABELS) + ".",
        epilog=_EPILOG_SCENARIO)
    swe.add_argument("sweep", type=Path, metavar="SWEEP.toml", help="sweep file (TOML)")
    swe.add_argument("-o", "--output", type=Path, metavar="STORE/",
                     help="store directory to write (or to resume); required unless --check")
    swe.add_argument("--chunk-size", type=_positive_int, metavar="N",
                     help="crossings per vectorised call (memory grows with it); overrides sweep.chunk_size")
    swe.add_argument("--workers", type=_workers, default="auto", metavar="N",
                     help="processes that run the chunks, each on one core: 'auto' (default: one per core for a "
                          "sweep large enough to pay their start) or a count (1: this process alone)")
    swe.add_argument("--check", action="store_true",
                     help="validate the sweep and print what would run (crossings, steps, MiB per chunk); run nothing")
    swe.add_argument("-q", "--quiet", action="store_true", help="no progress bar or messages on stderr")


def _identify_parser(sub) -> None:
    """``vbijax identify``: measured accelerations and the model's scenario."""
    ide = sub.add_parser(
        "identify", help="identify the bridge's stiffness factors from measured vehicle accelerations",
        description="Fit the EI factors of the scenario's beam, or of its deck's girder elements (its healthy "
                    "state; a damage in the scenario is kept as the truth to compare with), to the vehicle "
                    "accelerations in DATA (CSV: a time column in s and one column per vehicle DOF, m/s² or "
                    "rad/s², t = 0 when the first axle is at the left support; or an NPZ from "
                    "inverse.Measurement.save_npz) with inverse.identify, and write the identified factors, their "
                    "interval and the zones to RESULT (.npz). On a deck the pass runs in the scenario's "
                    "lane_offset.",
        epilog=_EPILOG_SCENARIO)
    ide.add_argument("data", type=Path, metavar="DATA.csv", help="measured accelerations (.csv or .npz)")
    ide.add_argument("--scenario", type=Path, required=True, metavar="SCENARIO.toml",
                     help="scenario file: beam, vehicle, speed (m/s), road, dt, integrator, contact of the model")
    ide.add_argument("-o", "--output", type=Path, required=True, metavar="RESULT.npz",
                     help="identification file to write (.npz)")
    ide.add_argument("--speed", type=_positive_float("m/s"), metavar="M/S",
                     help="speed of the measured crossing in m/s (default: the scenario's speed)")
    ide.add_argument("--time-column", default="time", metavar="NAME",
                     help="CSV header of the time column, in s (default: time)")
    ide.add_argument("--channels", nargs="+", metavar="NAME",
                     help="CSV columns to fit; they are vehicle DOF names (default: every column but the time)")
    ide.add_argument("--dt", type=_positive_float("s"), metavar="S",
                     help="model time step in s, apart from the record's (a record sampled every k steps is "
                          "compared at its own times; a finer one is resampled); default: the step of "
                          "inverse.identify's accuracy rule")
    ide.add_argument("--n-modes", type=_positive_int, metavar="N",
                     help="bridge modes in the model (default: the scenario's n_modes, whose default "
                          "'auto' is vbijax.auto_n_modes at the model step)")
    _fit_arguments(ide)


def _fit_arguments(ide: argparse.ArgumentParser) -> None:
    """Options of ``vbijax identify`` on the fit: misfit, optimizer, starts, zones, interval."""
    ide.add_argument("--misfit", choices=("time", "frequency"), default="time",
                     help="compare time histories or amplitude spectra (default: time)")
    ide.add_argument("--band", type=_positive_float("Hz"), nargs=2, metavar=("LOW", "HIGH"),
                     help="frequency band in Hz of the spectral misfit (with --misfit frequency)")
    ide.add_argument("--optimizer", choices=("lbfgs", "adam"), default="lbfgs", help="(default: lbfgs)")
    ide.add_argument("--max-iter", type=_positive_int, metavar="N", help="iterations per start (default: the "
                                                                         "optimizer's)")
    ide.add_argument("--n-starts", type=_positive_int, default=3, metavar="N",
                     help="starts run in parallel (default: 3)")
    ide.add_argument("--threshold", type=_fraction, default=0.05, metavar="LOSS",
                     help="EI loss (0 to 1) above which elements form a damage zone (default: 0.05)")
    ide.add_argument("--level", type=_fraction, default=0.9, metavar="P",
                     help="probability (0 to 1) of the Laplace interval (default: 0.9)")
    ide.add_argument("--no-uncertainty", action="store_true", help="skip the interval (faster)")
    ide.add_argument("--estimate-vehicle", nargs="+", metavar="FIELD",
                     help="vehicle fields estimated jointly (prior +-10 %%), e.g. body_mass")
    ide.add_argument("-q", "--quiet", action="store_true", help="no progress bar or messages on stderr")


def _plot_parser(sub) -> None:
    """``vbijax plot``: a figure of a result file, sweep store or identification file."""
    plo = sub.add_parser(
        "plot", help="draw a figure of a result file (NPZ) or a sweep store into an image",
        description="Draw a figure of the result file RESULT (.npz written by 'vbijax simulate'). Kinds: "
                    "summary (bridge and vehicle accelerations, spectrum with peaks, contact forces), "
                    "histories (bridge deflection mm and acceleration m/s², vehicle accelerations vs time s), "
                    "spectra (|X|/N vs Hz, peaks marked, bridge frequencies dotted), contact (tyre forces kN, "
                    "lift-off shaded), road (elevation mm vs x m). Given a sweep store (directory written by "
                    "'vbijax sweep'), draws the sweep summary: response change (%) and spectral peak shift (Hz) "
                    "against damage location (m) and severity (EI loss %). Given an identification file "
                    "(from 'vbijax identify'), draws the identified EI factors along the span (m) with their "
                    "interval and the true ones when known.")
    plo.add_argument("result", type=Path, metavar="RESULT.npz|STORE/",
                     help="result file from 'vbijax simulate' or 'vbijax identify', or a store from 'vbijax sweep'")
    plo.add_argument("-o", "--output", type=Path, required=True, metavar="FIG.png",
                     help="image to write; the format follows the suffix (.png, .pdf, .svg, ...)")
    plo.add_argument("--kind", choices=("summary", "histories", "spectra", "contact", "road"), default="summary",
                     help="which figure (default: summary)")
    plo.add_argument("--points", type=_finite_float, nargs="+", metavar="X",
                     help="bridge positions in m (default: the result file's output points)")
    plo.add_argument("--f-max", type=_positive_float("Hz"), metavar="HZ",
                     help="upper frequency of spectra in Hz (default: max(25 Hz, 5 x bridge f1), at most Nyquist)")
    plo.add_argument("--dpi", type=_dpi, default=120, help="resolution in dots per inch (default: 120)")
    plo.add_argument("--channel", default="vehicle_acceleration", metavar="NAME",
                     help="sweep summary: the output channel compared (default: vehicle_acceleration, m/s²)")
    plo.add_argument("--dof", type=_nonnegative_int, default=0, metavar="I",
                     help="sweep summary: index of the vehicle DOF or axle within the channel (default: 0)")
    plo.add_argument("--f-band", type=_positive_float("Hz"), nargs=2, metavar=("LOW", "HIGH"),
                     help="sweep summary: frequency band (Hz) of the spectral peak followed (default: 0.7 to 1.3 "
                          "x the healthy bridge's first frequency, where drive-by looks for it)")


def _progress(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


def _output_path(path: Path | None, suffix: str, option: str) -> Path:
    if path is None:
        raise _UserError(f"{option}: required (the {suffix} file to write)")
    if path.suffix.lower() != suffix:
        raise _UserError(f"{option}: the file name must end in {suffix}, got {path}")
    if path.is_dir():
        raise _UserError(f"{option}: {path} is a directory")
    return path


def _simulate(args) -> None:
    import numpy as np

    from ._io import export_csv, save_result
    from ._scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.points is not None and "deck" in scenario.config:
        raise _UserError("--points: a deck's (x, y) points are set in its file's [outputs] points")
    if args.points is not None:
        L = float(scenario.config["beam"]["length"])
        bad = [x for x in args.points if not 0.0 <= x <= L]
        if bad:
            raise _UserError(f"--points: must lie in [0, {L:g}] m (the bridge), got {bad[0]:g}")
    points = tuple(args.points) if args.points is not None else scenario.points
    if args.check:
        print(f"{args.scenario}: valid")
        print(scenario.describe())
        return
    out = _output_path(args.output, ".npz", "-o/--output")
    csv = args.csv
    if csv is not None:
        _output_path(csv, ".csv", "--csv")
    elif scenario.config["outputs"]["csv"]:
        csv = out.with_suffix(".csv")
    _progress(args, f"simulating {scenario.n_steps} steps of {scenario.dt:g} s ...")
    result = scenario.run()
    if not bool(result.finite):
        raise _UserError("the simulation diverged (non-finite response); nothing written. Reduce dt, or check the "
                         "integrator (a Newmark scheme with 2*beta < gamma is only conditionally stable) and the "
                         "vehicle parameters")
    save_result(out, result, scenario, points=points)
    written = [str(out)]
    if csv is not None:
        export_csv(csv, result, points)
        written.append(str(csv))
    acc_b = np.asarray(result.bridge_acceleration(np.asarray(points)))
    disp_b = np.asarray(result.bridge_displacement(np.asarray(points)))
    for k, x in enumerate(points):
        at = f"(x, y) = ({x[0]:g}, {x[1]:g}) m" if isinstance(x, tuple) else f"x = {x:g} m"
        print(f"bridge {at}: max |acceleration| {np.abs(acc_b[:, k]).max():.4g} m/s^2, "
              f"min deflection {disp_b[:, k].min():.4g} m")
    acc_v = np.asarray(result.vehicle_acceleration)
    for i, name in enumerate(result.dof_names):
        unit = "rad/s^2" if name in ("pitch", "roll") else "m/s^2"
        print(f"vehicle {name}: max |acceleration| {np.abs(acc_v[:, i]).max():.4g} {unit}")
    p = np.asarray(result.contact_force)
    lift = np.asarray(result.lift_off)
    print(f"contact force: min {p.min():.4g} N, max {p.max():.4g} N; lift-off in {int(lift.any(axis=1).sum())} of "
          f"{lift.shape[0]} steps")
    _progress(args, f"wrote {', '.join(written)}")


def _sweep(args) -> None:
    import json
    import time

    import numpy as np

    from ._io import _versions
    from ._sweep_plan import load_sweep_plan

    plan = load_sweep_plan(args.sweep)
    if args.chunk_size is not None:
        import dataclasses

        plan = dataclasses.replace(plan, chunk_size=args.chunk_size)
    if args.check:
        print(f"{args.sweep}: valid")
        print(plan.describe())
        return
    if args.output is None:
        raise _UserError("-o/--output: required (the store directory to write)")
    store = args.output
    if store.exists() and not store.is_dir():
        raise _UserError(f"-o/--output: {store} exists and is not a directory")
    _progress(args, f"sweep of {plan.n_scenarios} crossings, {plan.n_steps} steps each, chunks of "
                    f"{plan.chunk_size} ...")
    info = {"format": "vbijax.sweep-labels", "format_version": 1, "versions": _versions(),
            "sweep_source": str(args.sweep), "scenario": plan.scenario.config, "sweep": plan.config,
            "labels": plan.labels, "bridge_f1": plan.bridge_f1}
    json.dumps(info, allow_nan=False)  # the labels are stored as JSON: refuse what JSON cannot hold, before running
    start = time.perf_counter()
    out = plan.run(store=store, progress=not args.quiet, attrs={_SWEEP_LABELS: info}, workers=args.workers)
    print(f"{plan.n_scenarios} crossings in {time.perf_counter() - start:.1f} s; channels: "
          + ", ".join(f"{k} {tuple(out[k].shape)}" for k in plan.outputs))
    counts = np.asarray(out["n_samples"])
    for k in plan.outputs:
        # Samples after a crossing's own end are NaN by design; a NaN before it means a diverged run.
        bad = []
        for lo in range(0, plan.n_scenarios, plan.chunk_size):  # a chunk at a time: the store is read lazily
            block = np.asarray(out[k][lo:lo + plan.chunk_size])
            bad += [lo + j for j in range(block.shape[0]) if not np.all(np.isfinite(block[j, : counts[lo + j]]))]
        if bad:
            raise _UserError(f"the sweep diverged in {len(bad)} crossings (first: {bad[0]}) of channel {k}; "
                             f"reduce dt (the store {store} holds them)")
    _progress(args, f"wrote {store}")


def _identify(args) -> None:
    import numpy as np

    import inverse

    from ._grillage import Grillage
    from ._scenario import load_scenario

    scenario = load_scenario(args.scenario)
    src = f"{args.scenario}: "
    if scenario.speed is None:
        raise _UserError(f"{src}vehicle: identify takes one [vehicle] table, not [[vehicle]]")
    if scenario.acceleration != 0.0:
        raise _UserError(f"{src}acceleration: identify assumes a constant speed")
    if scenario.approach_length != 0.0:
        raise _UserError(f"{src}approach_length: identify assumes t = 0 when the first axle is at the left "
                         "support; set it to 0")
    out = _output_path(args.output, ".npz", "-o/--output")
    if args.band is not None and args.misfit != "frequency":
        raise _UserError("--band: only with --misfit frequency")
    speed = args.speed if args.speed is not None else scenario.speed
    suffix = args.data.suffix.lower()
    if not args.data.is_file():
        raise _UserError(f"{args.data}: no such file" if not args.data.exists() else f"{args.data}: not a file")
    if suffix == ".npz":
        if args.channels is not None or args.time_column != "time":
            raise _UserError("--channels/--time-column: only for CSV data; an NPZ names its channels")
        measurement = inverse.load_npz(args.data, speed)
    else:
        measurement = inverse.load_csv(args.data, speed, time_column=args.time_column, channels=args.channels,
                                       vehicle=scenario.vehicle)
    measurement = _in_lane(measurement, scenario, args.data)
    beam = scenario.beam
    # The damage field: a beam's elements, or a deck's girder elements (its first members, girder by girder).
    n_field = beam.n_girder_members if isinstance(beam, Grillage) else beam.n_elements
    truth = np.asarray(beam.stiffness_factors, float)[:n_field]
    healthy = beam.with_stiffness_factors(np.ones(np.size(beam.stiffness_factors)))
    options = {
        "dt": args.dt, "n_modes": scenario.n_modes if args.n_modes is None else args.n_modes, "misfit": args.misfit,
        "band": list(args.band) if args.band else None, "optimizer": args.optimizer, "max_iter": args.max_iter,
        "n_starts": args.n_starts, "threshold": args.threshold, "level": args.level,
        "uncertainty": not args.no_uncertainty, "vehicle_estimate": args.estimate_vehicle, "speed": speed,
    }
    _progress(args, f"identifying {n_field} stiffness factors from {measurement.n_samples} samples of "
                    f"{measurement.n_channels} channels ...")
    with warnings.catch_warnings():
        # Printed below as plain lines, once each, rather than as Python warnings with source lines.
        warnings.simplefilter("ignore", inverse.IdentificationWarning)
        ident = _run_identify(inverse, args, healthy, scenario, measurement, options)
    if not np.all(np.isfinite(ident.stiffness_factors)):
        raise _UserError("the identification returned non-finite factors; nothing written. Check the data, dt and "
                         "the scenario")
    inverse.save_identification(out, ident, scenario, true_factors=None if np.allclose(truth, 1.0) else truth,
                        data_file=args.data, options=options)
    print(ident.summary())
    for finding in ident.warnings:
        print(f"warning: {finding}", file=sys.stderr)
    _progress(args, f"wrote {out}")


def _in_lane(measurement, scenario, data):
    """The record in the scenario's lane on a deck (a record's own lane offset, from an NPZ, must agree)."""
    if "deck" not in scenario.config:
        return measurement
    lane = float(scenario.lane_offset or 0.0)
    if measurement.lane_offset not in (0.0, lane):
        raise _UserError(f"{data}: lane_offset: the record holds {measurement.lane_offset:g} m, the scenario "
                         f"{lane:g} m; one pass has one lane")
    return dataclasses.replace(measurement, lane_offset=lane)


def _run_identify(inverse, args, healthy, scenario, measurement, options):
    """``inverse.identify`` with the command's options."""
    model = inverse.ModelSettings(dt=args.dt, n_modes=options["n_modes"], integrator=scenario.integrator,
                                  contact=scenario.contact)
    misfit = inverse.Misfit(args.misfit, tuple(args.band) if args.band else None)
    optimiser = inverse.Optimiser(args.optimizer, n_starts=args.n_starts,
                                  **({"max_iter": args.max_iter} if args.max_iter is not None else {}))
    estimate = inverse.VehicleEstimate(tuple(args.estimate_vehicle)) if args.estimate_vehicle else None
    return inverse.identify(
        healthy, scenario.vehicle, [measurement], scenario.road, model=model, misfit=misfit, optimiser=optimiser,
        threshold=args.threshold, level=None if args.no_uncertainty else args.level, vehicle_estimate=estimate,
        progress=not args.quiet)


def _load_sweep_store(path: Path):
    from ._sweep import load_sweep

    try:
        sweep = load_sweep(path)
    except ValueError as exc:
        raise _UserError(str(exc)) from None
    info = sweep.attrs.get(_SWEEP_LABELS)
    if not isinstance(info, dict) or not isinstance(info.get("labels"), dict):
        raise _UserError(f"{path}: not a store written by 'vbijax sweep' (no {_SWEEP_LABELS!r} attribute)")
    f1 = info.get("bridge_f1")
    band = (0.7 * f1, 1.3 * f1) if isinstance(f1, (int, float)) and f1 > 0 else None
    return sweep, info["labels"], band


def _plot(args) -> None:
    import numpy as np

    from . import _plot as plots
    from ._io import load_points, load_result

    fmt = args.output.suffix.lower().lstrip(".")
    plots._plt()
    from matplotlib.backend_bases import FigureCanvasBase

    supported = FigureCanvasBase.get_supported_filetypes()
    if fmt not in supported:
        raise _UserError(f"-o/--output: unknown image format {args.output.suffix or '(no suffix)'!r}; "
                         f"use one of {', '.join('.' + s for s in sorted(supported))}")
    if args.output.is_dir():
        raise _UserError(f"-o/--output: {args.output} is a directory")
    if args.result.is_dir():
        sweep, labels, band = _load_sweep_store(args.result)
        fig = plots.plot_sweep(sweep, labels, channel=args.channel, dof=args.dof,
                               f_band=args.f_band if args.f_band is not None else band)
        args.output.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.output, dpi=args.dpi)
        print(f"wrote {args.output}", file=sys.stderr)
        return
    from ._io import archive_format

    if archive_format(args.result) == "vbijax.identification":
        import inverse

        ident = inverse.load_identification(args.result)
        fig = inverse.plot_identification(ident, ident.true_factors,
                                          title=f"identified EI factors ({args.result.name})")
        args.output.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.output, dpi=args.dpi)
        print(f"wrote {args.output}", file=sys.stderr)
        return
    result = load_result(args.result)
    if result.n_elements == 0:
        if args.points is not None:
            raise _UserError("--points: a deck result is drawn at the (x, y) points its run computed; "
                             "leave --points out")
        points = None  # the file's own (x, y) points
    else:
        points = args.points if args.points is not None else load_points(args.result)["points"].tolist()
        L = float(np.asarray(result.length))
        bad = [x for x in points if not 0.0 <= x <= L]
        if bad:
            raise _UserError(f"--points: must lie in [0, {L:g}] m (the bridge), got {bad[0]:g}")
    if args.kind == "road":
        fig = plots.plot_road(result)
    elif args.kind == "contact":
        fig = plots.plot_contact(result)
    elif args.kind == "spectra":
        fig = plots.plot_spectra(result, points, f_max=args.f_max)
    else:
        fig = plots.FIGURES[args.kind](result, points)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.output, dpi=args.dpi)
    print(f"wrote {args.output}", file=sys.stderr)


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    args = _parser().parse_args(argv)
    try:
        if args.command == "verify":
            from ._verify import run

            if args.out.exists() and not args.out.is_dir():
                raise _UserError(f"--out: {args.out} exists and is not a directory")
            text = run(args.out, progress=lambda m: print(m, file=sys.stderr))
            print(text)
            print(f"wrote {args.out / 'fig_8_4.png'}, {args.out / 'fig_8_5.png'}, {args.out / 'verification.md'}",
                  file=sys.stderr)
        elif args.command == "simulate":
            _simulate(args)
        elif args.command == "sweep":
            _sweep(args)
        elif args.command == "identify":
            _identify(args)
        elif args.command == "plot":
            _plot(args)
        return 0
    except (_UserError, ValueError, OSError) as exc:
        # One line: the messages of vbijax errors are single lines; OSError's carries the path.
        text = " ".join(str(exc).split()) or type(exc).__name__
        print(f"vbijax {args.command}: error: {text}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"vbijax {args.command}: error: {_OUT_OF_MEMORY}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        hint = "; rerun the same command to resume the store" if args.command == "sweep" else ""
        print(f"vbijax {args.command}: interrupted{hint}", file=sys.stderr)
        return 130
    except Exception as exc:
        # XLA's allocation failure is the user's problem size, not a bug: one line. Anything else is a bug
        # and keeps its traceback.
        if "RESOURCE_EXHAUSTED" in str(exc) and type(exc).__name__ in ("XlaRuntimeError", "JaxRuntimeError"):
            print(f"vbijax {args.command}: error: {_OUT_OF_MEMORY}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
