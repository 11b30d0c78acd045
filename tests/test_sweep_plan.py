"""Sweep files (vbijax._sweep_plan): the grid of crossings, its factors and roads, errors under their key path."""

import math

import jax
import numpy as np
import pytest
from test_scenario import SMALL, small

import vbijax as vb


def sweep_data(**sweep):
    data = small()
    data["sweep"] = {"locations": [6.25, 12.5], "severities": [0.2, 0.4], "zone_length": 6.25, **sweep}
    return data


def test_sweep_plan_grid_and_factors():
    plan = vb.parse_sweep(sweep_data(speeds=[8.0, 12.0], road_seeds=[3, 4]))
    # healthy + 2 locations x 2 severities, x 2 speeds, x 2 roads
    assert plan.n_scenarios == 5 * 2 * 2
    assert plan.labels["location"][:5] == [None, 6.25, 6.25, 12.5, 12.5]
    assert plan.labels["severity"][:5] == [0.0, 0.2, 0.4, 0.2, 0.4]
    assert plan.labels["speed"][:10] == [8.0] * 5 + [12.0] * 5 and plan.labels["seed"][::10] == [3, 4]
    base = np.asarray(plan.scenario.beam.stiffness_factors)  # the scenario's own damage zone stays
    zone = np.asarray(vb.zone_factors(plan.scenario.beam, 3.125, 9.375, 0.4))
    np.testing.assert_allclose(plan.factors[2], base * zone, rtol=1e-15)
    np.testing.assert_array_equal(plan.factors[0], base)
    assert isinstance(plan.road, vb.RandomRoad)
    np.testing.assert_array_equal(plan.road_keys[10], np.asarray(jax.random.PRNGKey(4)))
    # Every crossing runs as long as the slowest (8 m/s) and the road reaches the fastest's last position.
    assert plan.n_steps == math.ceil((25.0 + 6.0) / 8.0 / 0.01 - 1e-6)
    assert plan.road.start + plan.road.length >= 12.0 * plan.n_steps * 0.01
    kw = plan.sweep_kwargs()
    assert kw["chunk_size"] == 64 and kw["saveat"].channels == ("vehicle_acceleration", "midspan_acceleration")


def test_sweep_plan_without_seeds_shares_the_base_road():
    plan = vb.parse_sweep(sweep_data(healthy=False))
    assert plan.n_scenarios == 4 and None not in plan.labels["location"]
    assert isinstance(plan.road, vb.Profile) and plan.road_keys is None


@pytest.mark.parametrize("data, message", [
    (small(), "sweep: missing (required)"),
    (sweep_data(locations=[30.0]), "sweep.locations[0]: must be in [0, 25], got 30"),
    (sweep_data(severities=[1.0]), "sweep.severities[0]: must be in (0, 1), got 1"),
    (sweep_data(outputs=["vehicle_aceleration"]),
     "sweep.outputs[0]: unknown value 'vehicle_aceleration'; did you mean 'vehicle_acceleration'?"),
    (sweep_data(outputs=["bridge_acceleration"]), "sweep.bridge_points: give positions (m) for the bridge_*"),
    (sweep_data(chunks=4), "sweep.chunks: unknown key; did you mean 'chunk_size'?"),
    (sweep_data(speeds=[]), "sweep.speeds: must hold at least 1 entry, got 0"),
    (sweep_data(road_seeds=[1.5]), "sweep.road_seeds[0]: must be an integer in [0, 4.29497e+09], got a float"),
    ({**sweep_data(road_seeds=[1]), "road": {"type": "smooth"}}, "sweep.road_seeds: needs a random road"),
    ({**sweep_data(), "duration": 2.0}, "duration: not allowed in a sweep file"),
    ({**sweep_data(), "acceleration": 0.5}, "acceleration: not allowed in a sweep file"),
    ({**sweep_data(), "vehicle": [SMALL["vehicle"]]}, "vehicle: a sweep takes one vehicle"),
    (sweep_data(**{"speeds": [10.0, 20.0]}) | {"road": {**SMALL["road"], "length": 40.0}},
     "road.length: must be >= 68 m"),  # 20 m/s for the 3.1 s of the 10 m/s crossing, from -6 m
])
def test_sweep_errors_name_the_key(data, message):
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_sweep(data)
    assert str(info.value).startswith(message), str(info.value)


def test_the_base_scenario_is_read_once(monkeypatch):
    from vbijax import _scenario

    calls = []
    read = _scenario.read_crossing

    def counted(data):
        calls.append(1)
        return read(data)

    monkeypatch.setattr(_scenario, "read_crossing", counted)  # parse_scenario's too
    monkeypatch.setattr("vbijax._sweep_plan.read_crossing", counted)
    vb.parse_sweep(sweep_data(speeds=[8.0, 12.0]))
    assert len(calls) == 1


def test_the_road_covers_the_sweeps_crossings(tmp_path):
    # The base crossing (10 m/s) is not run: the profile is checked against the sweep's own stretch, 12 m/s for the
    # 3.9 s of the 8 m/s crossing.
    (tmp_path / "road.csv").write_text("-6, 0\n40, 0\n")
    data = sweep_data(speeds=[8.0, 12.0]) | {"road": {"type": "profile", "file": "road.csv"}}
    with pytest.raises(vb.ScenarioError) as info:
        vb.parse_sweep(data, base_dir=tmp_path)
    assert str(info.value) == ("road.file: the profile covers [-6, 40] m but the axles travel over [-6, 46.56] m; "
                               "extend it")
    (tmp_path / "road.csv").write_text("-6, 0\n47, 0\n")
    plan = vb.parse_sweep(data, base_dir=tmp_path)
    assert isinstance(plan.road, vb.Profile) and plan.n_steps == math.ceil(31.0 / 8.0 / 0.01 - 1e-6)
