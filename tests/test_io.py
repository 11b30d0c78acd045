"""Result files: exact NPZ round trip with metadata, refusal of bad files, CSV export."""

import dataclasses
import json
import os
import zipfile
from functools import lru_cache

import jax
import numpy as np
import pytest
from test_scenario import small

import vbijax as vb
from vbijax import _io


@lru_cache(maxsize=1)
def small_run():
    """(scenario, result) of the shared small case (computed once per session)."""
    scenario = vb.parse_scenario(small())
    return scenario, scenario.run()


def array_fields():
    return [f.name for f in dataclasses.fields(vb.Result) if f.name not in ("n_elements", "dof_names")]


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    scenario, result = small_run()
    path = tmp_path_factory.mktemp("io") / "run.npz"
    assert vb.save_result(path, result, scenario, points=[6.25, 12.5]) == path
    return path


def test_round_trip_is_exact(saved):
    _, result = small_run()
    back = vb.load_result(saved)
    assert isinstance(back, vb.Result)
    for name in array_fields():
        if name in _io.POINT_ARRAYS:
            continue
        if getattr(result, name) is None:  # an optional array the run did not produce
            assert getattr(back, name) is None, name
            continue
        a, b = np.asarray(getattr(result, name)), getattr(back, name)
        assert b.dtype == np.float64 and b.shape == a.shape, name
        np.testing.assert_array_equal(b, a, err_msg=name)
    # Saved at other points than the run's own: the histories there, from the modal ones.
    np.testing.assert_array_equal(back.points, [6.25, 12.5])
    np.testing.assert_array_equal(back.bridge_velocity_at_points, result.bridge_velocity(back.points))
    assert back.n_elements == result.n_elements and back.dof_names == result.dof_names
    # The methods work on the loaded arrays and give the same numbers.
    np.testing.assert_array_equal(back.bridge_acceleration(12.5), result.bridge_acceleration(12.5))
    np.testing.assert_array_equal(back.lift_off, result.lift_off)
    assert bool(back.finite)


def test_metadata_holds_scenario_versions_precision(saved):
    scenario, _ = small_run()
    meta = vb.load_metadata(saved)
    assert meta["format"] == "vbijax.result" and meta["format_version"] == 1
    assert meta["precision"] == "float64"
    assert meta["versions"] == {"vbijax": vb.__version__, "jax": jax.__version__, "numpy": np.__version__}
    assert meta["scenario"] == json.loads(json.dumps(scenario.config))
    assert meta["scenario"]["vehicle"]["front_tyre_stiffness"] == 1972900.0
    assert meta["dof_names"] == ["bounce", "pitch", "front_axle", "rear_axle"]
    # The scenario in the metadata is complete: it rebuilds the same run.
    again = vb.parse_scenario(meta["scenario"])
    np.testing.assert_array_equal(again.road.elevation, scenario.road.elevation)


def test_point_histories(saved):
    _, result = small_run()
    pts = vb.load_points(saved)
    np.testing.assert_array_equal(pts["points"], [6.25, 12.5])
    np.testing.assert_array_equal(pts["bridge_acceleration_at_points"],
                                  result.bridge_acceleration(np.array([6.25, 12.5])))
    np.testing.assert_allclose(pts["bridge_displacement_at_points"][:, 1], result.bridge_displacement(12.5),
                               rtol=1e-12, atol=1e-18)


def test_loading_never_unpickles(tmp_path, saved):
    marker = tmp_path / "UNPICKLED"

    class Trap:
        def __reduce__(self):
            return (marker.touch, ())

    with np.load(saved) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["contact_force"] = np.array([Trap()], dtype=object)
    evil = tmp_path / "evil.npz"
    np.savez(evil, **arrays)
    with pytest.raises(vb.ResultFileError, match="evil.npz: contact_force: refused"):
        vb.load_result(evil)
    assert not marker.exists()


def _rewrite(src, dst, **changes):
    """Copy of the NPZ ``src`` with entries replaced (None drops one)."""
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(dst, **arrays)
    return dst


def _meta(saved, **changes):
    meta = vb.load_metadata(saved)
    meta.update(changes)
    return np.array(json.dumps(meta))


@pytest.mark.parametrize("change, message", [
    (dict(contact_force=None), "contact_force: missing array"),
    (dict(t=np.arange(3, dtype=np.float32)), "t: must be float64 (the file's precision), got float32"),
    (dict(modal_acceleration=np.zeros((5, 2))), "modal_acceleration: expected shape"),
    (dict(metadata=None), "not a vbijax result file (no 'metadata' entry)"),
    (dict(metadata=np.array("{not json")), "metadata: not a JSON object"),
    (dict(metadata=np.arange(3.0)), "metadata: not a JSON object"),
])
def test_bad_files_are_refused(tmp_path, saved, change, message):
    path = _rewrite(saved, tmp_path / "bad.npz", **change)
    with pytest.raises(vb.ResultFileError) as info:
        vb.load_result(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)


def test_nan_result_is_not_returned_as_valid(tmp_path, saved):
    with np.load(saved) as z:
        acc = z["vehicle_acceleration"].copy()
    acc[7, 1] = np.nan
    path = _rewrite(saved, tmp_path / "nan.npz", vehicle_acceleration=acc)
    with pytest.raises(vb.ResultFileError, match="vehicle_acceleration: holds non-finite values"):
        vb.load_result(path)


@pytest.mark.parametrize("meta, message", [
    (dict(format="something"), "metadata.format: expected 'vbijax.result', got 'something'"),
    (dict(format_version=2), "metadata.format_version: this version reads 1 to 1 of 'vbijax.result', got 2"),
    (dict(n_elements="4"), "metadata.n_elements: must be an integer >= 0 (0 for a deck), got '4'"),
    (dict(n_elements=0, n_dof=None), "metadata.n_dof: a deck result needs its number of DOFs, an integer >= 1"),
    (dict(n_elements=0), "metadata.n_elements: 0 marks a deck result, whose points are (x, y) pairs (m) of shape "
                         "(n_p, 2); the file's points have shape (2,)"),
    (dict(n_elements=5), "mode_shapes: expected shape (12, 8)"),
    (dict(dof_names=["a"]), "vehicle_displacement: expected shape"),
])
def test_bad_metadata_is_refused(tmp_path, saved, meta, message):
    path = _rewrite(saved, tmp_path / "bad.npz", metadata=_meta(saved, **meta))
    with pytest.raises(vb.ResultFileError, match=f"^{tmp_path / 'bad.npz'}: "):
        vb.load_result(path)
    with pytest.raises(vb.ResultFileError) as info:
        vb.load_result(path)
    assert message in str(info.value)


def test_not_a_result_file(tmp_path, saved):
    with pytest.raises(vb.ResultFileError, match="none.npz: no such file"):
        vb.load_result(tmp_path / "none.npz")
    with pytest.raises(vb.ResultFileError, match="is a directory"):
        vb.load_result(tmp_path)
    text = tmp_path / "text.npz"
    text.write_text("t,x\n0,1\n")
    with pytest.raises(vb.ResultFileError, match="text.npz: not a vbijax result file .not an NPZ archive."):
        vb.load_result(text)
    npy = tmp_path / "one.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(vb.ResultFileError, match="not an NPZ archive"):
        vb.load_result(npy)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(saved.read_bytes()[:5000])
    with pytest.raises(vb.ResultFileError, match="cut.npz: "):
        vb.load_result(cut)
    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))
    with pytest.raises(vb.ResultFileError, match="no 'metadata' entry"):
        vb.load_result(plain)


def test_save_checks_its_arguments(tmp_path):
    scenario, result = small_run()
    with pytest.raises(ValueError, match="must end in .npz"):
        vb.save_result(tmp_path / "run.dat", result)
    with pytest.raises(ValueError, match="result: must be a vb.Result, got dict"):
        vb.save_result(tmp_path / "run.npz", {"t": 1})
    with pytest.raises(ValueError, match=r"points: must be bridge positions in \[0, 25\] m"):
        vb.save_result(tmp_path / "run.npz", result, points=[30.0])
    with pytest.raises(ValueError, match="metadata: must be JSON-serialisable"):
        vb.save_result(tmp_path / "run.npz", result, metadata={"x": float("nan")})
    # A failed save leaves nothing behind, not even its temporary file.
    assert list(tmp_path.iterdir()) == []
    path = vb.save_result(tmp_path / "sub" / "run.npz", result, metadata={"operator": "me"})
    assert vb.load_metadata(path)["user"] == {"operator": "me"} and vb.load_metadata(path)["scenario"] is None
    np.testing.assert_array_equal(vb.load_points(path)["points"], [12.5])  # midspan without a scenario
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert zipfile.is_zipfile(path)


def test_csv_export(tmp_path):
    _, result = small_run()
    path = vb.export_csv(tmp_path / "run.csv", result, points=[12.5])
    header = path.read_text().splitlines()[0].split(",")
    assert header[:6] == ["t [s]", "axle1_position [m]", "axle1_contact_force [N]", "axle1_contact_displacement [m]",
                          "axle1_road_elevation [m]", "axle1_lift_off [0/1]"]
    assert "pitch_acceleration [rad/s^2]" in header and "bounce_velocity [m/s]" in header
    assert header[-1] == "bridge_acceleration@12.5m [m/s^2]"
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    n_t = result.t.shape[0]
    assert table.shape == (n_t, len(header))
    col = {name: table[:, i] for i, name in enumerate(header)}
    # 17 significant digits: the numbers read back exactly.
    np.testing.assert_array_equal(col["t [s]"], result.t)
    np.testing.assert_array_equal(col["axle2_contact_force [N]"], result.contact_force[:, 1])
    np.testing.assert_array_equal(col["pitch_acceleration [rad/s^2]"], result.vehicle_acceleration[:, 1])
    np.testing.assert_array_equal(col["bridge_acceleration@12.5m [m/s^2]"], result.bridge_acceleration(12.5))
    np.testing.assert_array_equal(col["axle1_lift_off [0/1]"], np.asarray(result.lift_off)[:, 0])
    with pytest.raises(ValueError, match="must end in .csv"):
        vb.export_csv(tmp_path / "run.txt", result)


def test_csv_names_repeated_dofs_apart():
    _, result = small_run()
    twice = dataclasses.replace(result, dof_names=("body", "body", "pitch", "axle"))
    cols, _ = _io.csv_columns(twice, [12.5])
    assert "body1_displacement [m]" in cols and "body2_displacement [m]" in cols
    assert "axle_velocity [m/s]" in cols
    assert len(cols) == len(set(cols))


@pytest.mark.slow
def test_float32_runs_round_trip(tmp_path):
    scenario = vb.parse_scenario(small(precision="float32"))
    result = scenario.run()
    assert result.vehicle_acceleration.dtype == np.float32
    path = vb.save_result(tmp_path / "f32.npz", result, scenario)
    assert vb.load_metadata(path)["precision"] == "float32"
    back = vb.load_result(path)
    for name in array_fields():
        if getattr(result, name) is None:  # an optional array the run did not produce
            assert getattr(back, name) is None, name
            continue
        # The output points are positions given to the run, kept as given (float64).
        assert getattr(back, name).dtype == (np.float64 if name == "points" else np.float32), name
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name))
    # A float64 array in a float32 file is refused like any other mismatch.
    bad = _rewrite(path, tmp_path / "mixed.npz", t=np.asarray(result.t, np.float64))
    with pytest.raises(vb.ResultFileError, match="t: must be float32 .the file's precision., got float64"):
        vb.load_result(bad)
    with pytest.raises(vb.ScenarioError, match="precision: unknown value 'float16'; did you mean 'float64'"):
        vb.parse_scenario(small(precision="float16"))


def test_the_runs_own_points_are_saved_as_computed(tmp_path):
    """A run with output points (a scenario's) is saved with its in-loop histories, bit for bit."""
    scenario, result = small_run()
    assert result.points.shape == (len(scenario.points),)
    back = vb.load_result(vb.save_result(tmp_path / "own.npz", result, scenario))
    for name in _io.POINT_ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name), err_msg=name)
    # The same numbers as the histories from the modal coordinates, to rounding.
    np.testing.assert_allclose(result.bridge_acceleration_at_points, result.bridge_acceleration(result.points),
                               rtol=0, atol=1e-12 * float(np.max(np.abs(result.bridge_acceleration_at_points))))


def test_the_archive_container_round_trips_and_refuses_other_formats(tmp_path):
    path = vb.save_archive(tmp_path / "a.npz", "my.format", {"x": np.linspace(0.0, 1.0, 5)}, {"note": "é"},
                           format_version=2)
    assert vb.archive_format(path) == "my.format"
    meta, arrays = vb.load_archive(path, {"my.format": 2})
    assert meta["note"] == "é" and meta["format_version"] == 2 and "vbijax" in meta["versions"]
    np.testing.assert_array_equal(arrays["x"], np.linspace(0.0, 1.0, 5))
    with pytest.raises(vb.ResultFileError, match=r"metadata.format_version: this version reads 1 to 1 of "
                                                 r"'my.format', got 2"):
        vb.load_archive(path, {"my.format": 1})
    with pytest.raises(vb.ResultFileError, match=r"metadata.format: expected 'other', got 'my.format'"):
        vb.load_archive(path, {"other": 1})
    bad = tmp_path / "b.npz"
    np.savez(bad, metadata=np.array('{"format": 3, "format_version": 1}'))
    with pytest.raises(vb.ResultFileError, match=r"metadata.format: expected a format tag \(text\), got 3"):
        vb.archive_format(bad)


# ------------------------------------------------------------------------------------------ a deck's result file
DECK_POINTS = ((4.0, 0.75), (4.0, -0.75))


@lru_cache(maxsize=1)
def deck_run():
    """A full car in a lane of a two-girder deck, with deck points and a girder section (computed once)."""
    deck = vb.Grillage.uniform(length=8.0, n_girders=2, girder_spacing=1.5, n_elements=4, flexural_rigidity=5e9,
                               torsional_rigidity=5e8, mass_per_length=4000.0, torsional_inertia=500.0,
                               cross_flexural_rigidity=1e9, cross_torsional_rigidity=1e8, damping_ratio=0.02)
    car = vb.FullCar(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                     rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                     front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=1.5,
                     rear_distance=1.5, track_width=1.5)
    return vb.simulate(deck, car, speed=10.0, dt=4e-3, lane_offset=0.0, n_modes=6,
                       saveat=vb.SaveAt(bridge_points=DECK_POINTS, sections=[(4.0, 0.75)]))


@pytest.mark.slow
def test_a_deck_result_round_trips_with_its_own_points(tmp_path):
    result = deck_run()
    back = vb.load_result(vb.save_result(tmp_path / "deck.npz", result))
    assert back.n_elements == 0 and back.dof_names == result.dof_names
    for name in array_fields():
        if getattr(result, name) is None:
            assert getattr(back, name) is None, name
            continue
        np.testing.assert_array_equal(getattr(back, name), np.asarray(getattr(result, name)), err_msg=name)
    assert back.points.shape == (2, 2) and back.sections.shape == (1, 2)
    # A deck's response is read at the points the run computed: those columns, bit for bit.
    np.testing.assert_array_equal(back.bridge_acceleration(DECK_POINTS[1]), back.bridge_acceleration_at_points[:, 1])
    np.testing.assert_array_equal(back.bridge_displacement(DECK_POINTS[::-1]),
                                  back.bridge_displacement_at_points[:, ::-1])
    with pytest.raises(ValueError, match=r"x: \[4.0, 0.0\] m is not one of the points the run computed, "
                                         r"\[\[4.0, 0.75\], \[4.0, -0.75\]\]"):
        back.bridge_velocity((4.0, 0.0))
    with pytest.raises(ValueError, match=r"x: a deck's points are \(x, y\) pairs \(m\), got shape \(1,\)"):
        back.bridge_velocity([4.0])
    # Saved at some of its points: those histories only.
    some = vb.load_result(vb.save_result(tmp_path / "some.npz", result, points=[DECK_POINTS[1]]))
    np.testing.assert_array_equal(some.points, [DECK_POINTS[1]])
    np.testing.assert_array_equal(some.bridge_acceleration_at_points[:, 0], back.bridge_acceleration_at_points[:, 1])
    with pytest.raises(ValueError, match="is not one of the points the run computed"):
        vb.save_result(tmp_path / "other.npz", result, points=[(2.0, 0.0)])
    with pytest.raises(ValueError, match=r"points: a deck result's points are \(x, y\) pairs"):
        vb.save_result(tmp_path / "other.npz", result, points=[4.0])


def test_a_deck_result_exports_csv_and_plots(tmp_path, capsys):
    from test_cli import run_cli

    result = deck_run()
    csv = vb.export_csv(tmp_path / "deck.csv", result)
    header = csv.read_text().splitlines()[0].split(",")
    assert "bridge_acceleration@x4m_y-0.75m [m/s^2]" in header and "roll_acceleration [rad/s^2]" in header
    assert "front_left_axle_displacement [m]" in header
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, header.index("bridge_acceleration@x4m_y-0.75m [m/s^2]")],
                                  np.asarray(result.bridge_acceleration_at_points)[:, 1])
    npz = vb.save_result(tmp_path / "deck.npz", result)
    rc, _, stderr = run_cli(["plot", npz, "-o", tmp_path / "deck.png", "--dpi", "40"], capsys)
    assert rc == 0, stderr
    assert (tmp_path / "deck.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, _, stderr = run_cli(["plot", npz, "-o", tmp_path / "deck.png", "--points", "4"], capsys)
    assert rc != 0 and "--points: a deck result is drawn at the (x, y) points its run computed" in stderr
