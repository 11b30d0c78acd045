"""Scenario files: parse and load, defaults, top-level errors, the objects built, Abuodeh & Redmond's examples."""

import copy
import json
import math

import tomli_w
from pathlib import Path

import jax
import numpy as np
import pytest

import vbijax as vb
from vbijax import _verify

EXAMPLES = Path(__file__).parent.parent / "examples"

HALF_CAR = dict(
    body_mass=12404.0, pitch_inertia=172160.0, front_axle_mass=725.4, rear_axle_mass=725.4,
    front_suspension_stiffness=727812.0, rear_suspension_stiffness=1969034.0,
    front_tyre_stiffness=1972900.0, rear_tyre_stiffness=4735000.0, front_distance=3.0, rear_distance=3.0,
    front_suspension_damping=1e3, rear_suspension_damping=1e3, front_tyre_damping=100.0, rear_tyre_damping=100.0,
)


#: A small valid scenario (4 elements, 10 ms steps): cheap to build and to run. Shared by the
#: user-side test modules so that JAX compiles its shapes once per session.
SMALL = {
    "title": "small test case",
    "speed": 10.0,
    "approach_length": 0.0,
    "dt": 0.01,
    "beam": {
        "length": 25.0, "E": 2.75e10, "I": 0.12, "mass_per_length": 4800.0, "n_elements": 4, "damping_ratio": 0.02,
        "supports": [{"type": "pinned", "position": 0.0}, {"type": "roller", "position": "end"}],
        "damage": [{"start": 5.0, "end": 10.0, "loss": 0.2}],
    },
    "vehicle": {"type": "half_car", **HALF_CAR},
    "road": {"type": "iso8608", "class": "A", "seed": 0, "dx": 0.05},
    "integrator": {"type": "hht", "alpha": -0.3},
    "contact": {"type": "smooth", "smoothing_length": 1e-4, "iterations": 4},
    "outputs": {"points": [12.5], "csv": False},
}


def changed(base, **changes):
    """A deep copy of ``base`` with ``changes`` applied as ``{"beam.n_elements": 8}`` style paths (a value
    ``None`` removes the key)."""
    data = copy.deepcopy(base)
    for path, value in changes.items():
        *head, last = path.split(".")
        target = data
        for key in head:
            target = target[int(key)] if key.isdigit() else target[key]
        if value is None:
            del target[last]
        else:
            target[last] = value
    return data


def small(**changes):
    """A deep copy of SMALL with ``changes`` applied as ``{"beam.n_elements": 8}`` style paths."""
    return changed(SMALL, **changes)


def without(path):
    """A deep copy of SMALL without the key at ``path`` (``"beam.E"`` style)."""
    data = small()
    *head, last = path.split(".")
    target = data
    for key in head:
        target = target[int(key)] if key.isdigit() else target[key]
    del target[last]
    return data


def error_of(data, **kw) -> vb.ScenarioError:
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_scenario(data, **kw)
    return info.value


# --------------------------------------------------------------------------- examples and round trips
@pytest.mark.slow
@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_every_example_loads(path):
    if path.name.startswith("sweep_"):
        plan = vb.load_sweep_plan(path)
        assert plan.n_scenarios == len(plan.labels["location"]) and plan.memory_per_scenario > 0
        json.dumps(plan.config, allow_nan=False)
        return
    scenario = vb.load_scenario(path)
    assert scenario.source == str(path)
    # The normalised scenario goes into result metadata: it must be strict JSON.
    json.dumps(scenario.config, allow_nan=False)
    assert scenario.n_steps >= 1 and scenario.memory_estimate > 0
    # ... and it is itself a valid scenario, which normalises to itself.
    assert vb.parse_scenario(scenario.config, base_dir=path.parent).config == scenario.config


def test_quarter_car_example_is_the_seed_case():
    s = vb.load_scenario(EXAMPLES / "quarter_car.toml")
    ref = vb.Beam.uniform(**_verify.QUARTER_BEAM)
    assert float(s.beam.length) == 25.0 and s.beam.n_elements == 50
    np.testing.assert_array_equal(s.beam.flexural_rigidity, ref.flexural_rigidity)
    np.testing.assert_array_equal(s.beam.mass_per_length, ref.mass_per_length)
    assert s.vehicle == vb.SprungMass(mass=1200.0, stiffness=5e5)
    assert s.speed == 10.0 and s.dt == 1e-3 and s.road is None
    assert s.integrator == vb.HHT(alpha=-0.41421)
    assert s.points == (12.5,)


def test_half_car_example_reproduces_the_verify_road():
    s = vb.load_scenario(EXAMPLES / "half_car.toml")
    road = _verify._seed_road(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(s.road.x, road.x)
    np.testing.assert_array_equal(s.road.elevation, road.elevation)
    assert s.vehicle == vb.HalfCar(**_verify.HALF_VEHICLE)
    assert float(s.beam.damping_ratio) == 0.03


def test_defaults_are_filled_in():
    data = small()
    for key in ("dt", "approach_length", "integrator", "contact", "outputs"):
        data.pop(key)
    data["beam"].pop("supports")
    data["road"] = {"type": "iso8608", "seed": 3}
    s = vb.parse_scenario(data)
    c = s.config
    assert c["dt"] == 1e-3 and c["gravity"] == 9.81 and c["approach_length"] == 0.0
    assert c["integrator"] == {"type": "hht", "alpha": -0.41421}
    assert c["contact"] == {"type": "linear"}
    assert c["outputs"] == {"points": [12.5], "csv": False}
    assert c["beam"]["supports"] == [{"type": "pinned", "position": 0.0}, {"type": "pinned", "position": "end"}]
    assert c["road"]["class"] == "A" and c["road"]["dx"] == 0.01 and c["road"]["band"] == [0.001, 10.0]
    assert isinstance(s.contact, vb.LinearContact) and s.integrator == vb.HHT()


def test_default_road_covers_exactly_the_axle_path():
    s = vb.parse_scenario(small())
    # Half car: rear axle 6 m behind the front one; the front axle ends at L + 6 m after ceil(t/dt) steps.
    t_end = s.n_steps * s.dt
    assert float(s.road.x[0]) == pytest.approx(-6.0)
    assert float(s.road.x[-1]) >= 10.0 * t_end - 1e-9
    res = s.run()  # vb.simulate checks the coverage itself, and the run must be finite
    assert bool(res.finite)


def test_damage_zones_and_factors_multiply():
    data = small(**{"beam.stiffness_factors": [1.0, 0.5, 1.0, 1.0]})
    data["beam"]["damage"] = [{"start": 0.0, "end": 6.25, "loss": 0.2}, {"start": 3.125, "end": 12.5, "loss": 0.5}]
    s = vb.parse_scenario(data)
    # Elements are 6.25 m: element 0 loses 0.2 fully and 0.5 over half of it; element 1 0.5 fully and x 0.5.
    np.testing.assert_allclose(s.beam.stiffness_factors, [0.8 * 0.75, 0.5 * 0.5, 1.0, 1.0], rtol=1e-14)


def test_scenario_run_is_simulate():
    s = vb.parse_scenario(small())
    a = s.run()
    b = vb.simulate(s.beam, s.vehicle, **s.simulate_kwargs())
    np.testing.assert_array_equal(a.vehicle_acceleration, b.vehicle_acceleration)
    assert s.simulate_kwargs()["speed"] == 10.0


def test_several_vehicles():
    data = small()
    for key in ("speed", "approach_length"):
        data.pop(key)
    data["road"] = {"type": "smooth"}
    data["vehicle"] = [
        {"type": "quarter_car", "speed": 12.0, "start": -2.0, "body_mass": 4000.0, "axle_mass": 400.0,
         "suspension_stiffness": 4e5, "tyre_stiffness": 1.5e6},
        {"type": "moving_force", "speed": 8.0, "start": -10.0, "force": [5e4, 5e4], "axle_offsets": [0.0, 2.0]},
    ]
    s = vb.parse_scenario(data)
    assert isinstance(s.vehicle, list) and all(isinstance(v, vb.MovingVehicle) for v in s.vehicle)
    assert (s.vehicle[0].speed, s.vehicle[0].start, s.vehicle[1].start) == (12.0, -2.0, -10.0)
    assert s.speed is None and "speed" not in s.simulate_kwargs()
    # The last axle (moving force 2, 2 m behind x = -10 at 8 m/s) leaves at (25 + 12) / 8 s.
    assert s.n_steps == math.ceil((25.0 + 12.0) / 8.0 / 0.01 - 1e-6)


def test_linear_vehicle_matches_the_half_car():
    car = vb.HalfCar(**HALF_CAR).as_linear()
    data = small()
    data["vehicle"] = {
        "type": "linear", "mass": np.asarray(car.mass).tolist(), "damping": np.asarray(car.damping).tolist(),
        "stiffness": np.asarray(car.stiffness).tolist(), "contact_matrix": np.asarray(car.contact_matrix).tolist(),
        "tyre_stiffness": np.asarray(car.tyre_stiffness).tolist(),
        "tyre_damping": np.asarray(car.tyre_damping).tolist(),
        "axle_offsets": np.asarray(car.axle_offsets).tolist(), "dof_names": list(car.dof_names),
    }
    lin = vb.parse_scenario(data).vehicle
    assert lin.dof_names == car.dof_names
    np.testing.assert_array_equal(lin.stiffness, car.stiffness)
    np.testing.assert_allclose(lin.natural_frequencies(), car.natural_frequencies(), rtol=1e-12)


# --------------------------------------------------------------------------- errors name the key path
@pytest.mark.parametrize("data, message", [
    (small(sped=10.0), "sped: unknown key; did you mean 'speed'?"),
    (without("speed"), "speed: missing (required)"),
    (small(**{"beam.supports": [{"type": "pinned", "position": 0.0}]}), "beam: supports: the beam is a mechanism"),
    (small(dt=-1e-3), "dt: must be > 0, got -0.001"),
    (small(n_modes=11), "n_modes: must be an integer in [1, 10]"),  # 2 pins leave 8 free DOFs of 10
    (small(n_modes=9), "n_modes: must be an integer in [1, 8] (the beam's free DOFs), got 9"),
    (small(acceleration=-5.0), "acceleration: the vehicle stops before leaving the bridge"),
    (small(title=3), "title: must be a string, got an integer (3)"),
    (small(vehicle=[]), "vehicle: must hold at least one vehicle"),
])
def test_error_names_the_key_path(data, message):
    exc = error_of(data)
    assert str(exc).startswith(message), str(exc)
    assert isinstance(exc, ValueError) and "\n" not in str(exc)


def test_several_vehicles_errors():
    data = small()
    data["vehicle"] = [{"type": "sprung_mass", "mass": 1e3, "stiffness": 1e5, "speed": 10.0},
                       {"type": "sprung_mass", "mass": 1e3, "stiffness": 1e5}]
    assert str(error_of(data)).startswith("speed: not allowed with an array of vehicles")
    del data["speed"], data["approach_length"]
    assert str(error_of(data)) == "vehicle[1].speed: missing (required)"
    data["vehicle"][1]["speed"] = 10.0
    data["vehicle"][1]["force"] = 1.0
    assert str(error_of(data)).startswith("vehicle[1].force: unknown key")


def test_no_code_is_evaluated(tmp_path):
    marker = tmp_path / "MARKER"
    payload = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    path = tmp_path / "evil.toml"
    path.write_text(tomli_w.dumps(small(**{"beam.length": payload})))
    with pytest.raises(vb.ScenarioError, match=r"beam.length: must be a number \(m\) > 0, got a string"):
        vb.load_scenario(path)
    assert not marker.exists()


# --------------------------------------------------------------------------- files
def test_load_scenario_file_errors(tmp_path):
    with pytest.raises(vb.ScenarioError, match="nothere.toml: no such file"):
        vb.load_scenario(tmp_path / "nothere.toml")
    with pytest.raises(vb.ScenarioError, match="is a directory"):
        vb.load_scenario(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text("a = 1\nspeed = 1 2\n")
    with pytest.raises(vb.ScenarioError, match=r"bad.toml: not valid TOML: .*at line 2, column 11"):
        vb.load_scenario(bad)
    bad.write_bytes(b"title = '\xff\xfe'\n")
    with pytest.raises(vb.ScenarioError, match="bad.toml: not a UTF-8 text file"):
        vb.load_scenario(bad)
    bad.write_text(tomli_w.dumps(small(**{"vehicle.body_mass": 0})))
    exc = pytest.raises(vb.ScenarioError, vb.load_scenario, bad).value
    assert str(exc) == f"{bad}: vehicle.body_mass: must be > 0, got 0" and exc.key == "vehicle.body_mass"


def test_a_sweep_file_is_not_a_scenario():
    data = {**small(), "sweep": {"locations": [6.25, 12.5], "severities": [0.2, 0.4], "zone_length": 6.25}}
    with pytest.raises(vb.ScenarioError, match="^sweep: this is a sweep file: run it with 'vbijax sweep'"):
        vb.parse_scenario(data)
