"""The console script: simulate, plot, help texts, one-line errors with exit status 2."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_io import small_run
import tomli_w
from test_scenario import small

import vbijax as vb
from vbijax._cli import _parser, main


def run_cli(argv, capsys):
    """(exit status, stdout, stderr); argparse's own rejections exit through SystemExit."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture()
def case(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(tomli_w.dumps(small(outputs={"points": [6.25, 12.5], "csv": True})))
    return path


@pytest.mark.slow
def test_simulate_writes_result_csv_and_summary(case, tmp_path, capsys):
    out = tmp_path / "out" / "run.npz"
    rc, stdout, stderr = run_cli(["simulate", case, "-o", out], capsys)
    assert rc == 0, stderr
    res = vb.load_result(out)
    _, ref = small_run()  # the same scenario through the Python API
    np.testing.assert_array_equal(res.vehicle_acceleration, ref.vehicle_acceleration)
    meta = vb.load_metadata(out)
    assert meta["scenario_source"] == str(case) and meta["scenario"]["outputs"]["points"] == [6.25, 12.5]
    # outputs.csv = true: OUT.csv next to OUT.npz.
    table = np.loadtxt(out.with_suffix(".csv"), delimiter=",", skiprows=1)
    assert table.shape[0] == res.t.shape[0]
    peak = np.abs(np.asarray(ref.bridge_acceleration(6.25))).max()
    assert f"bridge x = 6.25 m: max |acceleration| {peak:.4g} m/s^2" in stdout
    assert "vehicle pitch: max |acceleration|" in stdout and "rad/s^2" in stdout
    assert stderr.splitlines()[-1] == f"wrote {out}, {out.with_suffix('.csv')}"


@pytest.mark.slow
def test_simulate_points_and_csv_options(case, tmp_path, capsys):
    out, csv = tmp_path / "run.npz", tmp_path / "elsewhere.csv"
    rc, stdout, _ = run_cli(["simulate", case, "-o", out, "--csv", csv, "--points", "5", "20", "-q"], capsys)
    assert rc == 0
    np.testing.assert_array_equal(vb.load_points(out)["points"], [5.0, 20.0])
    header = csv.read_text().splitlines()[0]
    assert "bridge_acceleration@5m [m/s^2]" in header and "bridge_acceleration@20m [m/s^2]" in header
    assert "bridge x = 20 m" in stdout


def test_simulate_check_runs_nothing(case, tmp_path, capsys):
    rc, stdout, _ = run_cli(["simulate", case, "--check"], capsys)
    assert rc == 0
    assert stdout.splitlines()[0] == f"{case}: valid"
    assert "time: 310 steps of 0.01 s (3.1 s)" in stdout
    assert not list(tmp_path.glob("*.npz"))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["summary", "histories", "spectra", "contact", "road"])
def test_plot_every_kind(tmp_path, capsys, kind):
    scenario, result = small_run()
    npz = vb.save_result(tmp_path / "run.npz", result, scenario)
    fig = tmp_path / "figs" / f"{kind}.png"
    rc, _, stderr = run_cli(["plot", npz, "-o", fig, "--kind", kind, "--dpi", "40", "--points", "12.5"], capsys)
    assert rc == 0, stderr
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, _ = run_cli(["plot", npz, "-o", tmp_path / f"{kind}.svg", "--kind", kind, "--f-max", "30"], capsys)
    assert rc == 0 and (tmp_path / f"{kind}.svg").read_text().lstrip().startswith("<?xml")


def _bad(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.mark.parametrize("argv, message", [
    (lambda d: ["simulate", _bad(d, "b.toml", small(**{"vehicle.front_tyre_stiffness": -3})), "-o", d / "o.npz"],
     "b.toml: vehicle.front_tyre_stiffness: must be > 0, got -3"),
    (lambda d: ["simulate", _bad(d, "b.toml", small(**{"vehicle.front_tyre_stifness": 3})), "-o", d / "o.npz"],
     "did you mean 'front_tyre_stiffness'?"),
    (lambda d: ["simulate", d / "missing.toml", "-o", d / "o.npz"], "missing.toml: no such file"),
    (lambda d: ["simulate", _bad(d, "b.toml", small(dt=1e-9)), "-o", d / "o.npz"], "b.toml: dt: the run needs about"),
    (lambda d: ["simulate", _bad(d, "ok.toml", small()), "-o", d / "o.txt"], "-o/--output: the file name must end "
                                                                             "in .npz"),
    (lambda d: ["simulate", _bad(d, "ok.toml", small())], "-o/--output: required"),
    (lambda d: ["simulate", _bad(d, "ok.toml", small()), "-o", d / "o.npz", "--csv", d / "o.xls"],
     "--csv: the file name must end in .csv"),
    (lambda d: ["simulate", _bad(d, "ok.toml", small()), "-o", d / "o.npz", "--points", "26"],
     "--points: must lie in [0, 25] m (the bridge), got 26"),
    (lambda d: ["simulate", _bad(d, "ok.toml", small()), "-o", d / "o.npz", "--points", "nan"],
     "argument --points: must be finite (m), got 'nan'"),
    (lambda d: ["simulate"], "the following arguments are required: SCENARIO.toml"),
    (lambda d: ["simulate", "a.toml", "--speed", "3"], "unrecognized arguments: --speed 3"),
    (lambda d: ["plot", d / "none.npz", "-o", d / "f.png"], "none.npz: no such file"),
    (lambda d: ["plot", _bad(d, "ok.toml", small()), "-o", d / "f.png"], "ok.toml: not a vbijax result file"),
    (lambda d: ["plot", d / "none.npz"], "the following arguments are required: -o/--output"),
    (lambda d: ["plot", d / "none.npz", "-o", "f.png", "--kind", "bode"], "argument --kind: invalid choice: 'bode'"),
    (lambda d: ["plot", d / "none.npz", "-o", "f.png", "--dpi", "5"], "argument --dpi: must be in [10, 1200]"),
    (lambda d: ["plot", d / "none.npz", "-o", "f.png", "--f-max", "-2"], "argument --f-max: must be finite and > 0"),
    (lambda d: ["verify", "--out", _bad(d, "file.toml", {})], "--out: "),
    (lambda d: ["bogus"], "argument COMMAND: invalid choice: 'bogus'"),
])
def test_errors_are_one_line_with_status_2(tmp_path, capsys, argv, message):
    rc, _, err = run_cli(argv(tmp_path), capsys)
    assert rc == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vbijax") and ": error: " in lines[0] and message in lines[0], lines[0]
    assert "Traceback" not in err and not list(tmp_path.glob("*.npz"))


@pytest.mark.slow
def test_diverging_run_writes_nothing(case, tmp_path, capsys, monkeypatch):
    # A run that blows up (e.g. Newmark with 2β < γ at too large a step) returns non-finite
    # histories; the CLI must refuse to write them as a result.
    _, result = small_run()
    acc = np.asarray(result.modal_acceleration).copy()
    acc[-1, 0] = np.inf
    monkeypatch.setattr(vb.Scenario, "run", lambda self: dataclasses.replace(result, modal_acceleration=acc))
    rc, _, err = run_cli(["simulate", case, "-o", tmp_path / "o.npz"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 2  # the progress line, then the error
    assert err.strip().splitlines()[-1].startswith("vbijax simulate: error: the simulation diverged")
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.csv").exists()


def test_help_lists_every_option_with_units():
    parser = _parser()
    subs = next(a for a in parser._actions if a.dest == "command").choices
    assert set(subs) == {"verify", "simulate", "sweep", "identify", "plot"}
    units = {"--points": "m", "--f-max": "Hz", "--dpi": "dots per inch", "--csv": "m/s²", "--check": "MiB",
             "--speed": "m/s", "--dt": "s", "--band": "Hz", "--f-band": "Hz", "--time-column": "in s",
             "--channel": "m/s²", "--chunk-size": "memory"}
    for name, sub in subs.items():
        text = sub.format_help()
        for action in sub._actions:
            for opt in action.option_strings:
                assert opt in text, (name, opt)
            if action.help is None:
                pytest.fail(f"{name} {action.option_strings or action.dest}: no help text")
            for opt in action.option_strings:
                if opt in units:
                    assert units[opt] in action.help, (name, opt)
    assert "docs/scenario-files.md" in subs["simulate"].format_help()


def test_console_script_end_to_end(tmp_path):
    """The installed entry point: a user mistake gives one stderr line, status 2, no traceback."""
    bad = _bad(tmp_path, "bad.toml", small(**{"beam.I": -0.12}))
    exe = Path(sys.executable).with_name("vbijax")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "vbijax._cli"]
    proc = subprocess.run([*cmd, "simulate", str(bad), "-o", str(tmp_path / "o.npz")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"vbijax simulate: error: {bad}: beam.I: must be > 0, got -0.12"


# --------------------------------------------------------------------------- sweep
@pytest.mark.slow
def test_sweep_runs_into_a_store_and_plots(tmp_path, capsys):
    data = small()
    data["sweep"] = {"locations": [12.5], "severities": [0.3], "zone_length": 6.25, "chunk_size": 2,
                     "outputs": ["vehicle_acceleration", "contact_force"]}
    path = _bad(tmp_path, "sweep.toml", data)
    store = tmp_path / "store"
    rc, stdout, err = run_cli(["sweep", path, "-o", store, "-q"], capsys)
    assert rc == 0, err
    assert stdout.startswith("2 crossings in ") and "vehicle_acceleration (2, 311, 4)" in stdout
    out = vb.load_sweep(store)
    plan = vb.parse_sweep(data)
    np.testing.assert_array_equal(out["stiffness_factors"], plan.factors)
    # The damaged crossing is the plain simulation of that beam.
    s = plan.scenario
    ref = vb.simulate(s.beam.with_stiffness_factors(plan.factors[1]), s.vehicle, **s.simulate_kwargs())
    n = int(out["n_samples"][1])
    np.testing.assert_allclose(out["contact_force"][1, :n], ref.contact_force, rtol=1e-9)
    labels = out.attrs["vbijax.sweep-labels"]["labels"]
    assert labels == {"location": [None, 12.5], "severity": [0.0, 0.3], "speed": [10.0, 10.0], "seed": [None, None]}
    fig = tmp_path / "sweep.png"
    rc, _, err = run_cli(["plot", store, "-o", fig, "--dpi", "40"], capsys)
    assert rc == 0 and fig.read_bytes()[:4] == b"\x89PNG", err
    rc, _, err = run_cli(["plot", store, "-o", fig, "--channel", "speed"], capsys)
    assert rc == 2 and "channel: 'speed' is not in the sweep" in err
    # --check validates and runs nothing; a store of other inputs is refused in one line.
    rc, stdout, _ = run_cli(["sweep", path, "--check"], capsys)
    assert rc == 0 and "sweep: 2 crossings" in stdout
    data["sweep"]["severities"] = [0.5]
    rc, _, err = run_cli(["sweep", _bad(tmp_path, "other.toml", data), "-o", store, "-q"], capsys)
    assert rc == 2 and len(err.splitlines()) == 1 and "holds a sweep of different inputs" in err


def test_sweep_errors(tmp_path, capsys):
    data = small()
    data["sweep"] = {"locations": [40.0], "severities": [0.3]}
    rc, _, err = run_cli(["sweep", _bad(tmp_path, "s.toml", data), "-o", tmp_path / "st"], capsys)
    assert rc == 2 and err.strip() == f"vbijax sweep: error: {tmp_path / 's.toml'}: sweep.locations[0]: must be in " \
                                      "[0, 25], got 40"
    rc, _, err = run_cli(["sweep", _bad(tmp_path, "s.toml", data), "--chunk-size", "0"], capsys)
    assert rc == 2 and "argument --chunk-size: must be an integer >= 1, got 0" in err
    for bad, why in (("0", "got 0"), ("all", "got 'all'")):
        rc, _, err = run_cli(["sweep", _bad(tmp_path, "s.toml", data), "--workers", bad], capsys)
        assert rc == 2 and f"argument --workers: must be 'auto' or an integer >= 1, {why}" in err
    data["sweep"]["locations"] = [5.0]
    rc, _, err = run_cli(["sweep", _bad(tmp_path, "s.toml", data)], capsys)
    assert rc == 2 and "-o/--output: required" in err


# --------------------------------------------------------------------------- identify
def _fake_identification(n):
    import inverse

    f = np.linspace(0.7, 1.0, n)
    return inverse.Identification(
        stiffness_factors=f, std=np.full(n, 0.01), lower=f - 0.02, upper=np.minimum(f + 0.02, 1.0), level=0.9,
        history=np.array([3.0, 2.0, 1.5]), start_histories=np.array([[3.0], [2.0], [1.5]]), objective=1.5,
        vehicles=(), vehicle_estimates=(), road=None, road_std=None, noise=(np.ones(2),), chi2_per_datum=(1.1,),
        element_length=25.0 / n, threshold=0.05, converged=True, n_iterations=2, elapsed=0.1, params={},
        posterior=None)


def test_identify_writes_a_result_and_plots(tmp_path, capsys, monkeypatch):
    import inspect

    import inverse

    scenario, result = small_run()
    data = tmp_path / "meas.csv"
    data.write_text("time,bounce,pitch\n" + "".join(
        f"{t!r},{a!r},{b!r}\n" for t, a, b in zip(np.asarray(result.t).tolist(),
                                                  np.asarray(result.vehicle_acceleration[:, 0]).tolist(),
                                                  np.asarray(result.vehicle_acceleration[:, 1]).tolist())))
    calls = []
    real = inspect.signature(inverse.identify)

    def fake(*args, **kwargs):
        real.bind(*args, **kwargs)  # the CLI must call the real signature
        calls.append((args, kwargs))
        return _fake_identification(args[0].n_elements)

    monkeypatch.setattr(inverse, "identify", fake)
    case = _bad(tmp_path, "case.toml", small())
    out = tmp_path / "id.npz"
    rc, stdout, err = run_cli(["identify", data, "--scenario", case, "-o", out, "--n-starts", "1", "--max-iter", "7",
                               "--misfit", "frequency", "--band", "0.5", "20", "-q"], capsys)
    assert rc == 0, err
    (beam, vehicle, measurements, road), kw = calls[0]
    assert np.all(np.asarray(beam.stiffness_factors) == 1.0)  # the healthy model ...
    assert measurements[0].channels == ("bounce", "pitch") and measurements[0].speed == 10.0
    assert kw["misfit"] == inverse.Misfit("frequency", (0.5, 20.0))
    assert kw["optimiser"] == inverse.Optimiser(max_iter=7, n_starts=1)
    np.testing.assert_array_equal(road.elevation, scenario.road.elevation)
    ident = inverse.load_identification(out)
    np.testing.assert_array_equal(ident.stiffness_factors, np.linspace(0.7, 1.0, 4))
    np.testing.assert_array_equal(ident.true_factors, scenario.beam.stiffness_factors)  # ... and the truth kept
    assert ident.metadata["options"]["misfit"] == "frequency" and len(ident.metadata["data"]["sha256"]) == 64
    assert ident.zones() == [(0.0, 18.75, pytest.approx(0.3))] and stdout.startswith("identification: objective 1.5")
    fig = tmp_path / "id.png"
    rc, _, err = run_cli(["plot", out, "-o", fig, "--dpi", "40"], capsys)
    assert rc == 0 and fig.read_bytes()[:4] == b"\x89PNG", err


@pytest.mark.parametrize("extra, message", [
    (["--band", "1", "2"], "--band: only with --misfit frequency"),
    (["--channels", "bounce", "nose"], "channels: ['nose'] not in the header"),
    (["--threshold", "1.5"], "argument --threshold: must be a number in (0, 1), got '1.5'"),
    (["--speed", "-3"], "argument --speed: must be finite and > 0 (m/s), got '-3'"),
])
def test_identify_errors(tmp_path, capsys, extra, message):
    data = tmp_path / "meas.csv"
    data.write_text("time,bounce,pitch\n0,0,0\n0.01,0,0\n")
    case = _bad(tmp_path, "case.toml", small())
    rc, _, err = run_cli(["identify", data, "--scenario", case, "-o", tmp_path / "id.npz", *extra], capsys)
    assert rc == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "id.npz").exists()


def test_identify_scenario_errors(tmp_path, capsys):
    data = tmp_path / "meas.csv"
    data.write_text("time,bounce\n0,0\n0.01,0\n")
    case = _bad(tmp_path, "case.toml", small(approach_length=5.0))
    rc, _, err = run_cli(["identify", data, "--scenario", case, "-o", tmp_path / "id.npz"], capsys)
    assert rc == 2 and "approach_length: identify assumes t = 0 when the first axle is at the left support" in err
    case = _bad(tmp_path, "ok.toml", small())
    rc, _, err = run_cli(["identify", tmp_path / "none.csv", "--scenario", case, "-o", tmp_path / "id.npz"], capsys)
    assert rc == 2 and "none.csv: no such file" in err
