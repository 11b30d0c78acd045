"""Scenario files on a deck: [deck], a full car in a lane, a two-track road, (x, y) outputs, errors by key."""

import jax
import numpy as np
import pytest
from test_scenario import SMALL, changed, error_of

import vbijax as vb

FULL_CAR = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
                rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
                front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=1.5,
                rear_distance=1.5, track_width=1.5)
DECK = dict(length=8.0, n_girders=3, girder_spacing=1.5, n_elements=4, flexural_rigidity=5e9,
            torsional_rigidity=5e8, mass_per_length=4000.0, torsional_inertia=500.0, cross_flexural_rigidity=1e9,
            cross_torsional_rigidity=1e8, damping_ratio=0.02)
#: A small deck crossing (3 girders of 4 elements, 4 ms steps): cheap to build and to run.
SMALL_DECK = {
    "speed": 10.0, "dt": 4e-3, "lane_offset": 0.75, "n_modes": 8,
    "deck": {**DECK, "damage": [{"girder": 2, "start": 2.0, "end": 4.0, "loss": 0.3}]},
    "vehicle": {"type": "full_car", **FULL_CAR},
    "road": {"type": "iso8608", "class": "A", "seed": 4, "dx": 0.05, "track_width": 1.5},
    "outputs": {"points": [[4.0, 1.5], [4.0, 0.0]]},
}


def deck(**changes):
    """A deep copy of SMALL_DECK with ``changes`` applied as ``{"deck.n_girders": 2}`` style paths."""
    return changed(SMALL_DECK, **changes)


@pytest.mark.slow
def test_a_deck_scenario_is_its_python_objects_and_runs_as_them():
    sc = vb.parse_scenario(deck())
    grillage = vb.Grillage.uniform(**DECK)
    np.testing.assert_array_equal(sc.beam.stiffness_factors,
                                  grillage.with_stiffness_factors(grillage.zone_factors(2, 2.0, 4.0, 0.3))
                                  .stiffness_factors)
    assert isinstance(sc.vehicle, vb.FullCar) and sc.lane_offset == 0.75
    assert sc.points == ((4.0, 1.5), (4.0, 0.0))
    # The normalised config is itself a valid scenario, which normalises to itself.
    assert vb.parse_scenario(sc.config).config == sc.config
    assert sc.describe().splitlines()[0].startswith("deck: L = 8 m, 3 girders of EI = 5e+09 N m^2")
    road = vb.iso8608_tracks(jax.random.PRNGKey(4), "A", sc.config["road"]["length"], track_width=1.5,
                             start=sc.config["road"]["start"], dx=0.05)
    ref = vb.simulate(sc.beam, vb.FullCar(**FULL_CAR), speed=10.0, dt=4e-3, lane_offset=0.75, road=road,
                      n_modes=8, saveat=vb.SaveAt(bridge_points=[(4.0, 1.5), (4.0, 0.0)]))
    res = sc.run()
    for name in ("vehicle_acceleration", "contact_force", "road_elevation", "bridge_acceleration_at_points"):
        np.testing.assert_array_equal(np.asarray(getattr(res, name)), np.asarray(getattr(ref, name)), err_msg=name)
    # Two tracks: the left and right wheels ride different profiles.
    assert not np.allclose(np.asarray(res.road_elevation)[:, 0], np.asarray(res.road_elevation)[:, 1])


def test_a_one_girder_deck_needs_no_spacing_and_takes_an_in_plane_vehicle():
    data = deck(**{"deck.n_girders": 1, "deck.girder_spacing": None, "deck.cross_flexural_rigidity": None,
                   "deck.cross_torsional_rigidity": None, "deck.damage": [], "lane_offset": 0.0,
                   "road.track_width": None, "outputs.points": [[4.0, 0.0]], "deck.supports": "fork"})
    data["vehicle"] = SMALL["vehicle"]
    sc = vb.parse_scenario(data)
    assert sc.beam.n_girders == 1 and sc.vehicle.dof_names == ("bounce", "pitch", "front_axle", "rear_axle")


@pytest.mark.parametrize("data, message", [
    ({**deck(), "beam": SMALL["beam"]}, "deck: give exactly one bridge: a [beam] table or a [deck] table"),
    (deck(deck=None), "beam: give exactly one bridge"),
    ({**SMALL, "lane_offset": 1.0}, "lane_offset: a beam has no width: a lane offset needs a [deck]"),
    ({**SMALL, "road": {**SMALL["road"], "track_width": 1.5}}, "road.track_width: a two-track road needs a [deck]"),
    (deck(**{"deck.damage.0.girder": 3}), "deck.damage[0].girder: must be an integer in [0, 2], got 3"),
    (deck(**{"deck.supports": "roller"}), "deck.supports: unknown value 'roller'; allowed: one of pinned, fork, fixed"),
    (deck(**{"deck.girder_spacing": None}), "deck.girder_spacing: missing (required)"),
    (deck(**{"deck.cross_spacing": 1.5}), "deck: cross_spacing"),
    (deck(lane_offset=1.0), "lane_offset: puts wheels at y = [1.75, 0.25, 1.75, 0.25] m, off the deck's width "
                            "[-1.5, 1.5] m"),
    (deck(**{"outputs.points": [[4.0, 2.0]]}), "outputs.points[0][1]: must be in [-1.5, 1.5], got 2"),
    (deck(**{"outputs.points": [4.0]}), "outputs.points[0]: must be an [x, y] pair (m) on a deck, got"),
    (deck(n_modes=200), "n_modes: must be an integer in [1, 45]"),
    (deck(**{"vehicle.roll_inertia": -1.0}), "vehicle.roll_inertia: must be > 0, got -1"),
])
def test_deck_errors_name_the_key_path(data, message):
    exc = error_of(data)
    assert str(exc).startswith(message), str(exc)


@pytest.mark.slow
def test_a_sweep_file_on_a_deck_sweeps_zones_per_girder(tmp_path, capsys):
    import tomli_w
    from test_cli import run_cli

    data = {**deck(), "sweep": {"severities": [0.3], "locations": [4.0], "zone_length": 2.0, "girders": [0, 2],
                                "bridge_points": [[4.0, 1.5]], "outputs": ["vehicle_acceleration",
                                                                           "bridge_acceleration"]}}
    plan = vb.parse_sweep(data)
    assert plan.n_scenarios == 3 and plan.labels["girder"] == [None, 0, 2]
    assert "x 2 girders + healthy" in plan.describe()
    base = np.asarray(plan.scenario.beam.stiffness_factors)
    np.testing.assert_array_equal(plan.factors[1], base * np.asarray(plan.scenario.beam.zone_factors(0, 3.0, 5.0, 0.3)))
    out = plan.run(progress=False, workers=1)
    # Each crossing is the scenario's simulate with its factors, to round-off.
    sc = plan.scenario
    kw = dict(sc.simulate_kwargs(), saveat=vb.SaveAt(bridge_points=[(4.0, 1.5)]))
    ref = vb.simulate(sc.beam.with_stiffness_factors(plan.factors[2]), sc.vehicle, **kw)
    n = int(out["n_samples"][2])
    a = np.asarray(ref.bridge_acceleration_at_points)
    np.testing.assert_allclose(out["bridge_acceleration"][2, :n], a, rtol=0, atol=1e-9 * np.abs(a).max())
    # The command line runs it into a store and plots it (columns per girder and zone).
    path = tmp_path / "deck_sweep.toml"
    path.write_text(tomli_w.dumps(data))
    rc, _, stderr = run_cli(["sweep", path, "-o", tmp_path / "store", "--workers", "1"], capsys)
    assert rc == 0, stderr
    rc, _, stderr = run_cli(["plot", tmp_path / "store", "-o", tmp_path / "sweep.png", "--dpi", "40"], capsys)
    assert rc == 0, stderr


@pytest.mark.parametrize("changes, message", [
    (dict(girders=[3]), "sweep.girders[0]: must be an integer in [0, 2], got 3"),
    (dict(girders=[0, 0]), "sweep.girders: girders repeated: [0, 0]"),
    (dict(outputs=["midspan_acceleration"]), "sweep.outputs[0]: midspan_acceleration is a beam's channel"),
    (dict(bridge_points=[[4.0, 3.0]]), "sweep.bridge_points[0][1]: must be in [-1.5, 1.5], got 3"),
])
def test_deck_sweep_errors_name_the_key_path(changes, message):
    sweep = {"severities": [0.3], "locations": [4.0], **changes}
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_sweep({**deck(), "sweep": sweep})
    assert str(info.value).startswith(message), str(info.value)
    with pytest.raises(vb.ScenarioError, match="sweep.girders: a beam has no girders"):
        vb.parse_sweep({**SMALL, "sweep": {"severities": [0.3], "locations": [4.0], "girders": [0]}})


def test_identify_from_the_command_line_fits_a_decks_girders_in_the_scenarios_lane(tmp_path, capsys, monkeypatch):
    import dataclasses
    import inspect

    import tomli_w
    from test_cli import _fake_identification, run_cli

    import inverse

    path = tmp_path / "deck.toml"
    path.write_text(tomli_w.dumps(deck()))
    sc = vb.parse_scenario(deck())
    res = sc.run()
    acc = np.asarray(res.vehicle_acceleration)[:, :2]
    data = tmp_path / "data.csv"
    data.write_text("time,bounce,pitch\n" + "".join(f"{t!r},{a!r},{b!r}\n"
                                                     for t, (a, b) in zip(np.asarray(res.t).tolist(), acc.tolist())))
    calls = []
    real = inspect.signature(inverse.identify)

    def fake(*args, **kwargs):
        real.bind(*args, **kwargs)  # the CLI must call the real signature
        calls.append((args, kwargs))
        return dataclasses.replace(_fake_identification(12), n_girders=3, element_length=2.0)

    monkeypatch.setattr(inverse, "identify", fake)
    out = tmp_path / "id.npz"
    rc, _, err = run_cli(["identify", data, "--scenario", path, "-o", out, "-q"], capsys)
    assert rc == 0, err
    (bridge, vehicle, measurements, road), _ = calls[0]
    assert isinstance(bridge, vb.Grillage) and np.all(np.asarray(bridge.stiffness_factors) == 1.0)
    assert isinstance(vehicle, vb.FullCar) and isinstance(road, vb.TwoTrackRoad)
    assert measurements[0].lane_offset == 0.75 and measurements[0].channels == ("bounce", "pitch")
    ident = inverse.load_identification(out)
    assert ident.n_girders == 3
    # The truth kept: the scenario's girder elements (its transverse members are not identified).
    np.testing.assert_array_equal(ident.true_factors, np.asarray(sc.beam.stiffness_factors)[:12])
    assert ident.true_factors.min() == pytest.approx(0.7)
    fig = tmp_path / "id.png"
    rc, _, err = run_cli(["plot", out, "-o", fig, "--dpi", "40"], capsys)
    assert rc == 0 and fig.read_bytes()[:4] == b"\x89PNG", err
    # A record from another lane is refused by name.
    other = tmp_path / "other.npz"
    inverse.Measurement(10.0, 4e-3, acc, ("bounce", "pitch"), None, lane_offset=-0.75).save_npz(other)
    rc, _, err = run_cli(["identify", other, "--scenario", path, "-o", tmp_path / "o.npz", "-q"], capsys)
    assert rc == 2 and "lane_offset: the record holds -0.75 m, the scenario 0.75 m" in err, err
