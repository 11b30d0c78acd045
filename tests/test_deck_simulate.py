"""Crossings of 3D decks (Grillage, ModalBridge) through the one engine of vb.simulate."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HC_VEHICLE
from finite_differences import ROUND_OFF, assert_directional_derivative

import vbijax as vb

L, E, I, M = 21.3, 200e9, 0.0842, 5600.0
EPS = np.finfo(float).eps
FULL = dict(body_mass=12404.0, pitch_inertia=172160.0, roll_inertia=31000.0, front_axle_mass=362.7,
            rear_axle_mass=362.7, front_suspension_stiffness=363906.0, rear_suspension_stiffness=984517.0,
            front_tyre_stiffness=986450.0, rear_tyre_stiffness=2367500.0, front_distance=3.0, rear_distance=3.0,
            track_width=2.0)


def _deck(**kw):
    """Three girders 2.5 m apart, transverse members every 2.13 m, 3 % Rayleigh damping."""
    return vb.Grillage.uniform(L, 3, 2.5, 10, E * I / 3, 3e9, M / 3, 600.0, 2e9, 2e8, cross_spacing=2.13,
                               damping_ratio=0.03, **kw)


@pytest.mark.slow
def test_one_girder_deck_runs_as_the_beam():
    n = 20
    beam = vb.Beam.uniform(L, E, I, M, n, damping_ratio=0.03)
    # Torsion stiff enough that modes 1 and 2, which fix the Rayleigh damping, are the bending ones.
    girder = vb.Grillage.uniform(L, 1, 0.0, n, E * I, 1e11, M, 2000.0, 1.0, 1.0, damping_ratio=0.03,
                                 supports="fork")
    phi = np.asarray(girder.modes()[1])
    bending = np.flatnonzero(np.abs(phi[2::3]).max(axis=0) < 1e-6 * np.abs(phi).max())
    car = vb.HalfCar(**HC_VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(0), "A", length=36.0, start=-7.0)
    # Fifteen bending modes on both (the girder's first 15 bending modes come first among its modes
    # with the torsion ones between them, which the wheels on the girder line do not excite).
    run = dict(speed=10.0, dt=1e-3, road=road, static_correction=False)
    on_beam = vb.simulate(beam, car, n_modes=15, saveat=vb.SaveAt(bridge_points=[L / 2]), **run)
    on_deck = vb.simulate(girder, car, n_modes=int(bending[14]) + 1, saveat=vb.SaveAt(bridge_points=[(L / 2, 0.0)]),
                          **run)
    # Two eigensolves of the same bending problem (one with the torsion DOFs beside it): agreement to
    # the forward model's round-off floor.
    for name in ("vehicle_acceleration", "contact_force", "bridge_acceleration_at_points"):
        a, b = np.asarray(getattr(on_beam, name)), np.asarray(getattr(on_deck, name))
        np.testing.assert_allclose(b, a, atol=ROUND_OFF * np.abs(a).max(), err_msg=name)


@pytest.mark.slow
def test_a_modal_bridge_from_the_grillage_reproduces_its_run():
    deck, car = _deck(), vb.FullCar(**FULL)
    points = vb.SaveAt(bridge_points=[(10.0, 0.0), (12.0, -2.5)])
    direct = vb.simulate(deck, car, speed=12.0, dt=2e-3, lane_offset=0.4, n_modes=None, saveat=points)
    modal = vb.simulate(deck.to_modal_bridge(), car, speed=12.0, dt=2e-3, lane_offset=0.4, saveat=points)
    for name in ("vehicle_acceleration", "contact_force", "bridge_displacement_at_points"):
        a, b = np.asarray(getattr(direct, name)), np.asarray(getattr(modal, name))
        np.testing.assert_allclose(b, a, atol=1e-12 * np.abs(a).max(), err_msg=name)


@pytest.mark.slow
def test_a_symmetric_car_on_the_centre_line_does_not_roll_and_an_offset_one_does():
    deck, car = _deck(), vb.FullCar(**FULL)
    points = vb.SaveAt(bridge_points=[(L / 2, -2.5), (L / 2, 2.5)])
    centre = vb.simulate(deck, car, speed=12.0, dt=2e-3, saveat=points, static_correction=False, n_modes=20)
    acc = np.asarray(centre.vehicle_acceleration)
    assert np.abs(acc[:, 2]).max() <= 1e-9 * np.abs(acc[:, 0]).max()  # roll
    p = np.asarray(centre.contact_force)
    np.testing.assert_allclose(p[:, 0], p[:, 1], rtol=1e-10)
    w = np.asarray(centre.bridge_displacement_at_points)
    np.testing.assert_allclose(w[:, 0], w[:, 1], atol=1e-10 * np.abs(w).max())
    offset = vb.simulate(deck, car, speed=12.0, dt=2e-3, saveat=points, static_correction=False, n_modes=20,
                         lane_offset=1.0)
    w = np.asarray(offset.bridge_displacement_at_points)
    assert w[:, 1].min() < w[:, 0].min() < 0  # the edge girder nearer the lane sags more
    assert np.abs(np.asarray(offset.vehicle_acceleration)[:, 2]).max() > 1e-4


@pytest.mark.slow
def test_vmap_over_damage_equals_a_loop_and_its_gradient_is_right():
    deck, car = _deck(), vb.FullCar(**FULL)
    saveat = vb.SaveAt(channels=("vehicle_acceleration",))

    def run(factors):
        return vb.simulate(deck.with_stiffness_factors(factors), car, speed=15.0, dt=2e-3, lane_offset=0.5,
                           n_modes=12, duration=1.6, saveat=saveat)["vehicle_acceleration"]  # with the correction

    factors = jnp.stack([jnp.ones(deck.n_members), deck.zone_factors(2, 9.0, 13.0, 0.3),
                         deck.zone_factors(0, 2.0, 6.0, 0.5)])
    batch = jax.jit(jax.vmap(run))(factors)
    for f, b in zip(factors, batch):
        a = run(f)
        np.testing.assert_allclose(b, a, atol=ROUND_OFF * np.abs(np.asarray(a)).max())

    def loss(f):
        return jnp.sum(run(f) ** 2)

    base = 0.9 * factors[1]
    direction = jax.random.uniform(jax.random.PRNGKey(1), (deck.n_members,), minval=-1.0)
    assert_directional_derivative(jax.grad(loss)(base) @ direction, loss, base, direction, h=5e-3)


@pytest.mark.slow
def test_grillage_residual_flexibility_completes_the_kept_modes():
    from vbijax._deck_model import residual_flexibility

    deck = _deck()
    omega, phi = deck.modes(10)
    free = deck.free_dofs
    k = np.asarray(deck.stiffness_matrix())[np.ix_(free, free)]
    kept = np.asarray(phi)[free] / np.asarray(omega) ** 2 @ np.asarray(phi)[free].T
    total = kept + np.asarray(residual_flexibility(deck, phi))[np.ix_(free, free)]
    inverse = np.linalg.inv(k)
    # R = K⁻¹P by one solve: exact up to the solve's round-off, cond(K)·eps of K⁻¹.
    np.testing.assert_allclose(total, inverse, atol=10 * np.linalg.cond(k) * EPS * np.abs(inverse).max())


@pytest.mark.slow
def test_the_static_correction_recovers_a_truncated_grillage():
    deck, car = _deck(), vb.FullCar(**FULL)
    kw = dict(speed=12.0, dt=1e-3, lane_offset=0.5,
              saveat=vb.SaveAt(bridge_points=[(L / 2, 0.0), (L / 4, 2.5), (2.0, -2.5)]))
    every = vb.simulate(deck, car, n_modes=None, **kw)
    corrected = vb.simulate(deck, car, n_modes=8, **kw)
    plain = vb.simulate(deck, car, n_modes=8, static_correction=False, **kw)
    # The left-out modes respond quasi-statically: the correction leaves only their dynamic part,
    # O((ω_load/ω_9)²) of their static one (measured: displacements 0.01 % against 0.2-0.5 % of peak).
    for name, gain in (("bridge_displacement_at_points", 10.0), ("contact_force", 4.0)):
        ref = np.asarray(getattr(every, name))
        err = [np.abs(np.asarray(getattr(r, name)) - ref).max(axis=0) for r in (corrected, plain)]
        assert np.all(err[0] * gain < err[1]), (name, err)
    assert every.residual_flexibility is None and corrected.residual_flexibility is not None


@pytest.mark.parametrize("kwargs, message", [
    (dict(lane_offset=2.0), r"lane_offset: puts wheels at y = \[3.0, 1.0, 3.0, 1.0\] m, off the deck's width"),
    (dict(saveat=vb.SaveAt(bridge_points=[(30.0, 0.0)])), "saveat.bridge_points: on a deck"),
    (dict(saveat=vb.SaveAt(channels=("midspan_acceleration",))), "midspan_\\* channels are a beam's"),
])
def test_bad_deck_runs_name_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        vb.simulate(_deck(), vb.FullCar(**FULL), speed=12.0, dt=2e-3, **kwargs)


def test_lanes_are_checked_by_one_public_rule_and_a_beam_has_none():
    deck, car = _deck(), vb.FullCar(**FULL)
    vb.check_lane(deck, car, 1.5)  # wheels at 2.5 and 0.5 m, on the deck's [-2.5, 2.5] m
    with pytest.raises(ValueError, match=r"lane_offset: puts wheels at y = \[2.6, 0.6, 2.6, 0.6\] m"):
        vb.check_lane(deck, car, 1.6)
    beam = vb.Beam.uniform(L, E, I, M, n_elements=10)
    half = vb.HalfCar(**HC_VEHICLE)
    with pytest.raises(ValueError, match="lane_offset: a beam has no width; it takes only 0"):
        vb.simulate(beam, half, speed=12.0, dt=2e-3, lane_offset=1.0)
    # The public mode count follows the deck's own rule (a beam's counts its free DOFs).
    assert vb.resolve_n_modes(None, deck, 1e-3) is None
    with pytest.raises(ValueError, match=r"model.n_modes: must be <= \d+ \(the deck's modes\)"):
        vb.resolve_n_modes(10_000, deck, 1e-3, field="model.n_modes")


def test_wheels_share_tracks_and_lanes_are_checked_inside_a_callers_jit():
    from types import SimpleNamespace

    from vbijax._deck_model import wheel_lines

    deck, car = _deck(), vb.FullCar(**FULL)
    seen = []

    def crossing(lane):
        def traced(factors):
            # jnp operations inside a jit are staged out: the wheels' offsets must still count as numbers,
            # or each wheel gets a track of its own (twice the static correction's work for a full car).
            seen.append(wheel_lines([SimpleNamespace(vehicle=car)]))
            return vb.simulate(deck.with_stiffness_factors(factors), car, speed=12.0, dt=2e-3, lane_offset=lane,
                               saveat=vb.SaveAt(channels=("vehicle_acceleration",)))["vehicle_acceleration"]
        return traced

    factors = jnp.ones(deck.n_members)
    jax.eval_shape(crossing(1.0), factors)
    assert seen == [(1, 0, 1, 0)]
    with pytest.raises(ValueError, match=r"lane_offset: puts wheels at y = \[3.0, 1.0, 3.0, 1.0\] m"):
        jax.jit(crossing(2.0))(factors)


def test_a_truncated_modal_bridge_needs_the_correction_off():
    bridge = _deck().to_modal_bridge(12)
    with pytest.raises(ValueError, match="static_correction: a ModalBridge has no stiffness matrix"):
        vb.simulate(bridge, vb.FullCar(**FULL), speed=12.0, dt=2e-3, n_modes=5)


@pytest.mark.slow
def test_auto_basis_under_vmap_over_damage():
    deck, car = _deck(), vb.FullCar(**FULL)
    # "auto" counts the undamaged deck's modes, so a vmap over damage keeps one basis.
    factors = jnp.stack([jnp.ones(deck.n_members), deck.zone_factors(1, 9.0, 13.0, 0.3)])
    out = jax.vmap(lambda f: vb.simulate(deck.with_stiffness_factors(f), car, speed=15.0, dt=2e-3, duration=0.4,
                                         saveat=vb.SaveAt(channels=("contact_force",)))["contact_force"])(factors)
    eager = vb.simulate(deck.with_stiffness_factors(factors[1]), car, speed=15.0, dt=2e-3, duration=0.4)
    np.testing.assert_allclose(out[1], eager.contact_force, rtol=1e-10)
