"""Two-track roads (vbijax._two_track): the isotropic coherence, its realisation, and wheels on their tracks."""

import math

import jax
import numpy as np
import pytest

import vbijax as vb

FULL = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
            rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
            front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0, rear_distance=3.0,
            track_width=2.0)


def test_isotropic_coherence_against_tabulated_bessel_values():
    # w = 2: γ = x·K₁(x), x = 2πnB; K₁(1) = 0.6019072302, K₁(2) = 0.1398658818 (Abramowitz & Stegun,
    # Table 9.8). w = 3: K_{3/2}(x) = √(π/2x)·e^{−x}(1 + 1/x), so γ = e^{−x}(1 + x) exactly.
    b = 2.0
    n = np.array([1.0, 2.0]) / (2 * math.pi * b)
    np.testing.assert_allclose(vb.isotropic_coherence(n, b), [0.6019072302, 2 * 0.1398658818], rtol=1e-9)
    x = np.array([0.1, 1.0, 3.0, 10.0])
    np.testing.assert_allclose(vb.isotropic_coherence(x / (2 * math.pi * b), b, waviness=3.0),
                               np.exp(-x) * (1 + x), rtol=1e-12)
    # Long waves are shared (γ → 1), short ones not (γ → 0), monotonically.
    g = vb.isotropic_coherence(np.geomspace(1e-4, 10.0, 200), b)
    assert g[0] > 0.999 and g[-1] < 1e-20 and np.all(np.diff(g) <= 0)


@pytest.mark.slow
def test_both_tracks_have_the_class_spectrum_and_the_cross_spectrum_of_the_model():
    # Harmonics at multiples of 1/L on stations that hold whole periods (the last station left out):
    # the DFT of each track gives each harmonic's complex amplitude exactly. Per realisation the left
    # amplitude is the class's, Re(c_L c̄_R)/|c_L|² = γ + √(1 − γ²)·cos(θ − ψ) (variance (1 − γ²)/2) and
    # |c_R|²/|c_L|² = 1 + 2γ√(1 − γ²)·cos(θ − ψ) (variance 2γ²(1 − γ²)): over N keys each mean lies within
    # 5 standard errors of γ and of 1.
    length, dx, b, n_keys = 40.0, 0.05, 1.8, 400
    keys = jax.random.split(jax.random.PRNGKey(1), n_keys)
    def tracks(k):
        road = vb.iso8608_tracks(k, "C", length, track_width=b, dx=dx, band=(1 / length, 2.0))
        return road.left.elevation, road.right.elevation

    left_all, right_all = (np.asarray(a) for a in jax.vmap(tracks)(keys))
    left, right = left_all[:, :-1], right_all[:, :-1]
    cl, cr = np.fft.rfft(left, axis=1), np.fft.rfft(right, axis=1)
    j = np.array([1, 4, 10, 20, 40, 80])  # harmonics n = j/L
    n = j / length
    gamma = vb.isotropic_coherence(n, b)
    cross = np.real(cl[:, j] * np.conj(cr[:, j])) / np.abs(cl[:, j]) ** 2
    se = np.sqrt((1 - gamma**2) / 2 / n_keys)
    assert np.all(np.abs(cross.mean(axis=0) - gamma) < 5 * se + 1e-12), (cross.mean(axis=0), gamma)
    power = np.abs(cr[:, j]) ** 2 / np.abs(cl[:, j]) ** 2
    assert np.all(np.abs(power.mean(axis=0) - 1) < 5 * np.sqrt(2 * gamma**2 * (1 - gamma**2) / n_keys) + 1e-12)
    # The left track is iso8608's road of the first split key, exactly.
    one = vb.iso8608(jax.random.split(keys[0])[0], "C", length, dx=dx, band=(1 / length, 2.0))
    np.testing.assert_allclose(left_all[0], np.asarray(one.elevation), rtol=0, atol=1e-15)


def _deck():
    return vb.Grillage.uniform(21.3, 3, 2.5, 10, 200e9 * 0.0842 / 3, 3e9, 5600.0 / 3, 600.0, 2e9, 2e8,
                               cross_spacing=2.13, damping_ratio=0.03)


@pytest.mark.slow
def test_wheels_ride_their_own_tracks():
    # Identical tracks are the one-profile run, bit for bit; different tracks roll the car, and each
    # wheel's road input is its own track's.
    deck, car = _deck(), vb.FullCar(**FULL)
    tracks = vb.iso8608_tracks(jax.random.PRNGKey(4), "B", 36.0, track_width=2.0, start=-7.0)
    same = vb.TwoTrackRoad(tracks.left, tracks.left)
    one = vb.simulate(deck, car, speed=12.0, dt=2e-3, road=tracks.left, n_modes=12)
    two_same = vb.simulate(deck, car, speed=12.0, dt=2e-3, road=same, n_modes=12)
    np.testing.assert_array_equal(two_same.vehicle_acceleration, one.vehicle_acceleration)
    assert np.abs(np.asarray(one.vehicle_acceleration)[:, 2]).max() < 1e-9 * np.abs(one.vehicle_acceleration).max()
    two = vb.simulate(deck, car, speed=12.0, dt=2e-3, road=tracks, n_modes=12)
    x = np.asarray(two.axle_position)
    left, right = np.asarray(tracks.left(x)), np.asarray(tracks.right(x))
    np.testing.assert_allclose(two.road_elevation, np.stack([left[:, 0], right[:, 1], left[:, 2], right[:, 3]], 1),
                               rtol=0, atol=1e-15)
    acc = np.abs(np.asarray(two.vehicle_acceleration))
    assert acc[:, 2].max() > 0.05 * acc[:, 1].max()  # roll, against pitch


def test_bad_two_track_input_is_refused_by_name():
    a = vb.Profile(np.array([0.0, 1.0, 2.0]), np.zeros(3))
    with pytest.raises(ValueError, match="TwoTrackRoad.right: its stations must be the left track's"):
        vb.TwoTrackRoad(a, vb.Profile(np.array([0.0, 1.0, 3.0]), np.zeros(3)))
    with pytest.raises(ValueError, match="TwoTrackRoad.left: must be a vb.Profile"):
        vb.TwoTrackRoad(np.zeros(3), a)
    with pytest.raises(ValueError, match="track_width"):
        vb.iso8608_tracks(jax.random.PRNGKey(0), "A", 10.0, track_width=0.0)
    with pytest.raises(ValueError, match="coherence: must give a value in"):
        vb.iso8608_tracks(jax.random.PRNGKey(0), "A", 10.0, track_width=2.0, coherence=lambda n: 2.0 + 0 * n)


def test_a_random_road_with_a_track_width_draws_two_tracks_also_under_jit():
    recipe = vb.RandomRoad("B", length=30.0, start=-5.0, dx=0.05, track_width=1.8)
    key = jax.random.PRNGKey(7)
    direct = vb.iso8608_tracks(key, "B", 30.0, start=-5.0, dx=0.05, track_width=1.8)
    drawn = recipe.sample(key)
    traced = jax.jit(recipe.sample)(key)  # a sweep draws it inside its compiled program
    assert isinstance(drawn, vb.TwoTrackRoad) and isinstance(traced, vb.TwoTrackRoad)
    peak = float(np.abs(direct.left.elevation).max())
    for road in (drawn, traced):
        for track in ("left", "right"):
            np.testing.assert_allclose(getattr(road, track).elevation, getattr(direct, track).elevation,
                                       rtol=0, atol=1e-12 * peak)
    assert isinstance(vb.RandomRoad("B", length=30.0).sample(key), vb.Profile)
