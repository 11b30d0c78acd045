"""``vb.SaveAt``: one output specification for simulate, vmap of it and sweep."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb


@pytest.fixture(scope="module")
def run(small_beam, hc_vehicle):
    kw = dict(speed=12.0, dt=2e-3)
    full = vb.simulate(small_beam, hc_vehicle, saveat=vb.SaveAt(bridge_points=[5.0, 10.65]), **kw)
    keep = vb.SaveAt(channels=("vehicle_acceleration", "contact_force", "midspan_acceleration",
                               "bridge_displacement"), bridge_points=(5.0,))
    return full, vb.simulate(small_beam, hc_vehicle, saveat=keep, **kw), keep, kw


def test_channels_are_the_results_fields_at_the_same_points(run):
    full, out, keep, _ = run
    assert set(out) == set(keep.channels) | {"t"}
    np.testing.assert_array_equal(out["t"], full.t)
    # The same program, the same arithmetic: what a Result holds, bit for bit or to round-off.
    np.testing.assert_allclose(out["vehicle_acceleration"], full.vehicle_acceleration, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["contact_force"], full.contact_force, rtol=1e-13)
    scale = float(jnp.max(jnp.abs(full.bridge_acceleration_at_points)))
    np.testing.assert_allclose(out["midspan_acceleration"], full.bridge_acceleration_at_points[:, 1],
                               rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(out["bridge_displacement"], full.bridge_displacement_at_points[:, :1],
                               rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(full.bridge_displacement_at_points))))
    assert out["bridge_displacement"].shape == (full.t.shape[0], 1)


@pytest.mark.slow
def test_a_vmap_of_simulate_gives_what_sweep_stores(small_beam, hc_vehicle, run):
    _, _, keep, kw = run
    factors = np.stack([np.ones(12), np.asarray(vb.zone_factors(small_beam, 8.0, 12.0, 0.3))])
    batched = jax.jit(jax.vmap(lambda f: vb.simulate(small_beam.with_stiffness_factors(f), hc_vehicle, saveat=keep,
                                                     **kw)))(factors)
    swept = vb.sweep(small_beam, hc_vehicle, factors, saveat=keep, progress=False, **kw)
    # The sweep's program takes the vehicle and the shared speed as compile-time constants, which
    # XLA folds: the same arithmetic in another order, within the forward model's round-off floor
    # (~1e-10 of the peak from the eigensolve; tests/finite_differences.py), as in test_sweep.
    for name in keep.channels:
        assert batched[name].shape == swept[name].shape, name
        np.testing.assert_allclose(swept[name], batched[name], rtol=0,
                                   atol=1e-9 * float(np.max(np.abs(batched[name]))), err_msg=name)


@pytest.mark.parametrize("kwargs, message", [
    (dict(channels=("velocity",)), "saveat.channels: unknown channel 'velocity'"),
    (dict(channels=()), "saveat.channels: name at least one channel"),
    (dict(channels="vehicle_acceleration"), "saveat.channels: must be a tuple of channel names"),
    (dict(channels=("contact_force", "contact_force")), "saveat.channels: channels repeated"),
    (dict(channels=("bridge_velocity",)), "saveat.bridge_points: give positions"),
    (dict(bridge_points=[[1.0, 2.0, 3.0]]),
     r"saveat.bridge_points: must be a sequence of positions x \(m\), or of \(x, y\)"),
    (dict(bridge_points=[np.nan]), "saveat.bridge_points: must be finite positions"),
    (dict(acceleration="HHT"), "saveat.acceleration: must be one of"),
])
def test_bad_specifications_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        vb.SaveAt(**kwargs)
