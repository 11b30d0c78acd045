"""Road profiles: ISO 8608 spectral method, interpolation, tyre-patch filter."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb


def test_iso8608_amplitudes_follow_the_class_psd():
    # With the band starting at Δn = 1/L, every harmonic falls on a DFT bin of
    # the profile over [0, L): its amplitude must be √(2 G_d(n) Δn) exactly.
    L, dx = 50.0, 0.01
    road = vb.iso8608(jax.random.PRNGKey(1), "C", length=L, dx=dx, band=(1 / L, 5.0))
    r = np.asarray(road.elevation)[:-1]
    amp = 2 * np.abs(np.fft.rfft(r)) / r.size
    n = np.arange(1, int(round(5.0 * L)) + 1) / L
    expected = np.sqrt(2 * vb.ISO8608_GD["C"] * (n / 0.1) ** -2.0 / L)
    np.testing.assert_allclose(amp[1: n.size + 1], expected, rtol=1e-9)
    assert amp[n.size + 2:].max() < 1e-12


def test_iso8608_classes_scale_by_four_and_seed_value():
    gd = [vb.ISO8608_GD[c] for c in "ABCDEFGH"]
    np.testing.assert_allclose(np.array(gd[1:]) / np.array(gd[:-1]), 4.0)
    key = jax.random.PRNGKey(0)
    a = vb.iso8608(key, "A", length=30.0)
    seed = vb.iso8608(key, "A", length=30.0, gd=32e-6)
    np.testing.assert_allclose(seed.elevation, a.elevation * math.sqrt(2.0), rtol=1e-12)


@pytest.mark.parametrize("kw", [
    dict(length=36.0, start=-7.0),                                     # dn = 1/length: one DFT of n_x − 1
    dict(length=36.0, gd=32e-6, dn=1.0 / 21.3),                        # the seed road: period 2130 < n_x
    dict(length=10.0, dx=0.5),                                         # harmonics above Nyquist, folded
])
def test_iso8608_by_fft_is_the_harmonic_sum(kw, monkeypatch):
    from vbijax import _road

    dn, length, dx = kw.get("dn", 1.0 / kw["length"]), kw["length"], kw.get("dx", 0.01)
    n_x = round(length / dx) + 1
    assert _road._dft_period(dn, length / (n_x - 1), n_x, round(10.0 / dn)) is not None  # the FFT runs
    assert _road._dft_period(0.0123, 0.01, 3601, 813) is None  # no integral period: the direct sum
    key = jax.random.PRNGKey(3)
    fast = np.asarray(vb.iso8608(key, "A", **kw).elevation)
    monkeypatch.setattr(_road, "_dft_period", lambda *args: None)
    direct = np.asarray(vb.iso8608(key, "A", **kw).elevation)
    # The same sum, reordered: round-off of phases up to 2π·10 c/m·36 m ≈ 2e3 rad (~1e-13 rad), times √n_freq.
    assert np.abs(fast - direct).max() < 1e-12 * np.sqrt(np.mean(direct ** 2))


def test_profile_interpolation_and_slope():
    x = jnp.linspace(0.0, 10.0, 11)
    p = vb.Profile(x, 0.01 * x**2)
    assert float(p(2.5)) == pytest.approx(0.01 * (4 + 9) / 2)
    assert float(p.slope(2.5)) == pytest.approx(0.01 * (9 - 4))


def test_moving_average_of_a_sinusoid_is_a_sinc():
    wavelength, patch = 2.0, 0.3
    x = jnp.linspace(0.0, 20.0, 20001)
    p = vb.Profile(x, jnp.sin(2 * jnp.pi * x / wavelength)).moving_average(patch)
    k = math.pi * patch / wavelength
    inner = (x > 1.0) & (x < 19.0)
    expected = jnp.sin(2 * jnp.pi * x / wavelength) * math.sin(k) / k
    np.testing.assert_allclose(p.elevation[inner], expected[inner], atol=1e-6)


@pytest.mark.slow
def test_road_moves_the_vehicle(hc_beam, hc_vehicle):
    smooth = vb.simulate(hc_beam, hc_vehicle, speed=10.0)
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=40.0, start=-10.0)
    rough = vb.simulate(hc_beam, hc_vehicle, speed=10.0, road=road)
    assert float(jnp.std(rough.vehicle_acceleration[:, 0])) > 3 * float(jnp.std(smooth.vehicle_acceleration[:, 0]))
    np.testing.assert_allclose(rough.road_elevation[:, 0], road(rough.axle_position[:, 0]))


@pytest.mark.slow
def test_a_vmap_over_keys_gives_a_batch_of_roads_each_of_which_runs_as_itself():
    # JAX rebuilds vmap's outputs with a leading batch axis on every leaf: a batch of profiles (and of
    # two-track roads), which the constructor's 1-D check must not refuse, and which a vmap of simulate maps.
    keys = jax.random.split(jax.random.PRNGKey(4), 3)
    kw = dict(length=20.0, start=-6.0, dx=0.05)
    roads = jax.vmap(lambda k: vb.iso8608(k, "B", **kw))(keys)
    tracks = jax.vmap(lambda k: vb.iso8608_tracks(k, "B", track_width=1.8, **kw))(keys)
    assert roads.elevation.shape == (3, 401) and tracks.right.x.shape == (3, 401)  # 20 m at 5 cm
    beam = vb.Beam.uniform(length=10.0, E=2e11, I=0.01, mass_per_length=4000.0, n_elements=4)
    car = vb.QuarterCar(body_mass=4000.0, axle_mass=400.0, suspension_stiffness=4e5, tyre_stiffness=2e6)

    def run(road):
        return vb.simulate(beam, car, speed=20.0, dt=2e-3, road=road).vehicle_acceleration

    batch = jax.jit(jax.vmap(run))(roads)
    for i, k in enumerate(keys):
        # Each member is the road of its key (one FFT each, batched or not: round-off of the transform).
        one, pair = vb.iso8608(k, "B", **kw), vb.iso8608_tracks(k, "B", track_width=1.8, **kw)
        for got, want in ((roads.elevation[i], one.elevation), (tracks.right.elevation[i], pair.right.elevation)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(np.asarray(want)).max())
        np.testing.assert_allclose(batch[i], run(one), rtol=0, atol=1e-10 * np.abs(np.asarray(batch[i])).max())
