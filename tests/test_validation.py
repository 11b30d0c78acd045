"""Bad input: a ValueError naming the field and its allowed range, before tracing."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from conftest import HC_VEHICLE, QC_BEAM


@pytest.mark.parametrize("field, value", [
    ("length", 0.0), ("length", -1.0), ("length", float("nan")), ("E", -2.0), ("I", 0.0),
    ("mass_per_length", float("inf")),
])
def test_beam_fields(field, value):
    with pytest.raises(ValueError, match=field):
        vb.Beam.uniform(**{**QC_BEAM, field: value})


def test_n_elements():
    with pytest.raises(ValueError, match="n_elements.*>= 1"):
        vb.Beam.uniform(**{**QC_BEAM, "n_elements": 0})
    with pytest.raises(ValueError, match="n_elements"):
        vb.Beam.uniform(**{**QC_BEAM, "n_elements": 2.5})


def test_stiffness_factors(qc_beam):
    with pytest.raises(ValueError, match=r"stiffness_factors.*shape \(50,\)"):
        qc_beam.with_stiffness_factors(jnp.ones(49))
    with pytest.raises(ValueError, match=r"stiffness_factors.*\(0, 1\]"):
        qc_beam.with_stiffness_factors(jnp.full(50, 1.2))
    with pytest.raises(ValueError, match=r"stiffness_factors.*\(0, 1\]"):
        qc_beam.with_stiffness_factors(jnp.zeros(50))


@pytest.mark.parametrize("field", ["body_mass", "front_tyre_stiffness", "rear_distance"])
def test_vehicle_fields(field):
    with pytest.raises(ValueError, match=f"HalfCar.{field}.*> 0.*-3"):
        vb.HalfCar(**{**HC_VEHICLE, field: -3.0})


def test_sprung_mass_and_damping():
    with pytest.raises(ValueError, match="SprungMass.mass"):
        vb.SprungMass(mass=0.0, stiffness=1.0)
    with pytest.raises(ValueError, match="SprungMass.damping.*>= 0"):
        vb.SprungMass(mass=1.0, stiffness=1.0, damping=-1.0)


@pytest.mark.parametrize("alpha", [-0.6, 0.1, float("nan")])
def test_hht_alpha_range(alpha):
    with pytest.raises(ValueError, match=r"HHT.alpha.*\[-0.5, 0\]"):
        vb.HHT(alpha=alpha)


@pytest.mark.parametrize("kw, field", [
    (dict(speed=0.0), "speed"), (dict(speed=-10.0), "speed"), (dict(speed=float("inf")), "speed"),
    (dict(speed=10.0, dt=0.0), "dt"), (dict(speed=10.0, dt=-1e-3), "dt"),
    (dict(speed=10.0, saveat="exact"), "saveat: must be a vb.SaveAt or None, got str"),
])
def test_simulate_scalars(qc_beam, kw, field):
    with pytest.raises(ValueError, match=field):
        vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), **kw)


def test_road_too_short(qc_beam):
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=20.0)
    with pytest.raises(ValueError, match=r"road: the profile covers \[0, 20\] m"):
        vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=10.0, road=road)


def test_unknown_road_class():
    with pytest.raises(ValueError, match="road_class.*A–H.*'Z'"):
        vb.iso8608(jax.random.PRNGKey(0), "Z")


def test_profile_must_increase():
    with pytest.raises(ValueError, match="Profile.x.*increasing"):
        vb.Profile(jnp.array([0.0, 2.0, 1.0]), jnp.zeros(3))
    with pytest.raises(ValueError, match="Profile.elevation: must be an array of numbers \\(m\\), got str"):
        vb.Profile(jnp.array([0.0, 1.0]), "flat")


def test_rigid_support_off_node():
    with pytest.raises(ValueError, match="supports: a rigid support must sit on a node"):
        vb.Beam.uniform(**QC_BEAM, supports=[("pinned", 0.0), ("pinned", 12.3), ("pinned", "end")])


def test_mechanism_refused():
    with pytest.raises(ValueError, match="mechanism"):
        vb.Beam.uniform(**QC_BEAM, supports=[("pinned", 0.0)])


def test_traced_speed_needs_duration(qc_beam):
    with pytest.raises(ValueError, match="duration: required"):
        jax.vmap(lambda s: vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=s).t)(jnp.array([9.0, 10.0]))


def test_float32_is_refused(qc_beam):
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(ValueError, match="float64"):
            vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=10.0)
    finally:
        jax.config.update("jax_enable_x64", True)


@pytest.mark.slow
def test_constructors_accept_tracers(qc_beam):
    # The same constructors run under jit with abstract values: no check may fire.
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=30.0)

    @jax.jit
    def f(m, k, loss):
        veh = vb.SprungMass(mass=m, stiffness=k)
        factors = vb.zone_factors(qc_beam, 10.0, 12.5, loss)
        return vb.simulate(qc_beam.with_stiffness_factors(factors), veh, speed=10.0, dt=2e-3,
                           road=road).vehicle_acceleration

    assert np.all(np.isfinite(np.asarray(f(1200.0, 5e5, 0.2))))


@pytest.mark.slow
def test_ahead_of_time_lowering_takes_vehicles_and_roads(small_beam):
    # jit(f).lower rebuilds the arguments with placeholder leaves: their checks must let them pass.
    car = vb.HalfCar(**HC_VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=small_beam.length + 14.0, start=-7.0)

    def run(car, road):
        res = vb.simulate(small_beam, car, speed=12.0, dt=4e-3, road=road, n_modes=4, duration=2.0)
        return res.vehicle_acceleration

    text = jax.jit(run).lower(car, road).as_text()
    assert "while" in text or "scan" in text


def test_a_beam_that_failed_its_checks_fails_them_again(small_beam):
    # A repeated call skips the checks of a beam that passed them, never of one that failed.
    car = vb.HalfCar(**HC_VEHICLE)
    bad = dataclasses.replace(small_beam, stiffness_factors=jnp.full(small_beam.n_elements, 1.5))
    for _ in range(2):
        with pytest.raises(ValueError, match=r"beam.stiffness_factors: must lie in \(0, 1\]"):
            vb.simulate(bad, car, speed=12.0, dt=4e-3)
