"""vmap of simulate: the scenarios-last time loop and the grouped set-up give vmap's values and
JAX's own derivatives, with vmap, grad and jacfwd composed either way."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HC_VEHICLE

import vbijax as vb
from vbijax._batching import vmap_batch_last, vmap_in_chunks

SMALL = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=12, damping_ratio=0.03)
ROAD = vb.RandomRoad("A", length=40.0, start=-7.0).sample(jax.random.PRNGKey(3))


@pytest.fixture(scope="module")
def case():
    beam = vb.Beam.uniform(**SMALL)
    veh = vb.HalfCar(**HC_VEHICLE)
    factors = 1 - 0.3 * jax.random.uniform(jax.random.PRNGKey(1), (5, 12))
    return beam, veh, factors


def _acc(beam, veh, f, **kw):
    res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=12.0, dt=2e-3, road=ROAD, duration=0.6, **kw)
    return res.vehicle_acceleration


def _close(a, b, rtol=1e-9):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * np.abs(b).max())


@pytest.mark.slow
def test_vmap_in_groups_with_padding_equals_loop(case, monkeypatch):
    """5 scenarios in groups of 2 (the last padded): each as simulated alone; set-up and loop both batched."""
    from vbijax import _simulate

    beam, veh, factors = case
    alone = [_acc(beam, veh, f) for f in factors]
    monkeypatch.setattr(_simulate, "VMAP_GROUP", 2)
    jax.clear_caches()  # the group size is read when simulate is traced
    try:
        batched = jax.vmap(lambda f: _acc(beam, veh, f, saveat=vb.SaveAt(bridge_points=[5.0])))(factors)
    finally:
        jax.clear_caches()
    assert batched.shape[0] == 5
    for i in range(5):
        _close(batched[i], alone[i])


@pytest.mark.slow
def test_groups_on_cpu_one_group_on_an_accelerator(case, monkeypatch):
    """The batched layout by backend: on CPU a vmap of 40 runs as a map over 3 groups (of 14, the last
    padded); on an accelerator as one."""
    from vbijax import _simulate

    beam, veh, _ = case
    factors = jnp.ones((40, 12))

    def scan_lengths():
        jax.clear_caches()  # the group size is read when simulate is traced
        jaxpr = jax.make_jaxpr(jax.vmap(lambda f: _acc(beam, veh, f)))(factors)
        return {eqn.params["length"] for eqn in _equations(jaxpr.jaxpr) if eqn.primitive.name == "scan"}

    rule = _simulate.vmap_group
    monkeypatch.setattr(_simulate, "vmap_group", lambda: rule("cpu"))
    assert 3 in scan_lengths()
    for backend in ("gpu", "tpu"):
        monkeypatch.setattr(_simulate, "vmap_group", lambda b=backend: rule(b))
        assert 3 not in scan_lengths(), backend
    jax.clear_caches()


def _equations(jaxpr):
    """Every equation of ``jaxpr`` and of the jaxprs nested in its equations' parameters."""
    for eqn in jaxpr.eqns:
        yield eqn
        for param in eqn.params.values():
            for sub in (param if isinstance(param, (tuple, list)) else (param,)):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None:
                    yield from _equations(getattr(inner, "jaxpr", inner))


@pytest.mark.slow
def test_loop_runs_with_the_scenarios_last(case):
    """The compiled time loop of a vmap carries its state as (…, n_scenarios): the batching rule is used."""
    beam, veh, factors = case
    text = jax.jit(jax.vmap(lambda f: _acc(beam, veh, f))).lower(factors).compile().as_text()
    n_modes = vb.auto_n_modes(beam, 2e-3)
    loops = [line for line in text.splitlines() if " while(" in line]
    # The time loop's carry: the bridge rows [q; q̇; q̈; f_q] of the five scenarios, scenarios last.
    assert any(f"f64[4,{n_modes},5]" in line for line in loops)
    assert not any(f"f64[5,4,{n_modes}]" in line for line in loops)


@pytest.mark.slow
def test_derivatives_under_vmap_are_those_of_each_scenario(case):
    beam, veh, factors = case

    def loss(f):
        return jnp.sum(_acc(beam, veh, f)[:, :2] ** 2)

    # Each scenario's gradient alone (reverse mode without vmap: tests/test_autodiff.py checks it
    # against central differences), then reverse mode of and under vmap, and forward mode of it
    # (the Gauss–Newton Jacobians of inverse/ are forward mode of vmapped passes).
    g = np.stack([np.asarray(jax.grad(loss)(f)) for f in factors[:2]])
    _close(jax.vmap(jax.grad(loss))(factors[:2]), g, 1e-8)
    _close(jax.grad(lambda F: jnp.sum(jax.vmap(loss)(F)))(factors[:2]), g, 1e-8)
    jac = jax.jacfwd(lambda f: jax.vmap(loss)(jnp.stack([f, f * 0.9])))(factors[0])
    _close(jac[0], g[0], 1e-8)


@pytest.mark.slow
def test_nested_vmap_and_mapped_drive(case):
    beam, veh, factors = case
    nested = jax.vmap(jax.vmap(lambda f: _acc(beam, veh, f)))(factors[:4].reshape(2, 2, 12))
    _close(nested.reshape((4,) + nested.shape[2:]), jax.vmap(lambda f: _acc(beam, veh, f))(factors[:4]))
    # A drive per scenario (speeds mapped): element indices and shape functions batched too.
    speeds = jnp.array([9.0, 12.0])
    run = lambda s: vb.simulate(beam, veh, speed=s, dt=2e-3, road=ROAD, duration=0.6).vehicle_acceleration
    by_speed = jax.vmap(run)(speeds)
    for i in range(2):
        _close(by_speed[i], run(speeds[i]))


@pytest.mark.slow
def test_only_the_points_mapped(case):
    """vmap over bridge_points alone: the loop state is not mapped, the point histories are; grad of it too."""
    beam, veh, factors = case
    pts = jnp.array([[4.0], [10.65]])

    def at(p, f=factors[0]):
        res = vb.simulate(beam.with_stiffness_factors(f), veh, speed=12.0, dt=2e-3, road=ROAD, duration=0.6,
                          saveat=vb.SaveAt(bridge_points=p))
        return res.bridge_acceleration_at_points[:, 0]

    batched = jax.vmap(at)(pts)
    for i in range(2):
        _close(batched[i], at(pts[i]))
    g = jax.grad(lambda f: jnp.sum(jax.vmap(lambda p: at(p, f))(pts) ** 2))(factors[0])
    g_ref = sum(jax.grad(lambda f, p=p: jnp.sum(at(p, f) ** 2))(factors[0]) for p in pts)
    _close(g, g_ref, 1e-8)


@pytest.mark.slow
def test_bridge_points_are_the_modal_fields(case):
    beam, veh, factors = case
    res = vb.simulate(beam.with_stiffness_factors(factors[0]), veh, speed=12.0, dt=2e-3, road=ROAD,
                      saveat=vb.SaveAt(bridge_points=[0.0, 5.0, 21.3]))
    x = np.array([0.0, 5.0, 21.3])
    for name in ("displacement", "velocity", "acceleration"):
        own = np.asarray(getattr(res, f"bridge_{name}_at_points"))
        assert own.shape == (res.t.shape[0], 3)
        _close(own, getattr(res, f"bridge_{name}")(x), 1e-12)
    np.testing.assert_array_equal(np.asarray(res.bridge_displacement_at_points)[:, [0, 2]], 0.0)  # supports
    empty = vb.simulate(beam, veh, speed=12.0, dt=2e-3)
    assert empty.points.shape == (0,) and empty.bridge_acceleration_at_points.shape == (empty.t.shape[0], 0)


@pytest.mark.parametrize("points, match", [
    ([-1.0], r"bridge_points: must lie in \[0, 21.3\] m, got \[-1.0\]"),
    ([5.0, 30.0], r"bridge_points: must lie in \[0, 21.3\] m, got \[5.0, 30.0\]"),
    ([float("nan")], r"bridge_points: must be finite positions \(m\), got \[nan\]"),
    ([[1.0, 2.0]], r"bridge_points: must be a sequence of positions \(m\), got shape \(1, 2\)"),
])
def test_bad_bridge_points(case, points, match):
    beam, veh, _ = case
    with pytest.raises(ValueError, match=match):
        vb.simulate(beam, veh, speed=12.0, dt=2e-3, saveat=vb.SaveAt(bridge_points=points))


def _toy(a, b, c):
    """A batch-last function of a loop state ``a``, a constant ``b`` and a shared table ``c``."""
    def body(x, k):
        return 0.9 * x + b * jnp.sin(x) + c[k], None

    out, _ = jax.lax.scan(body, a, jnp.arange(c.shape[0]))
    return {"x": out, "sum": jnp.sum(c, axis=0) + 0.0 * out}


def test_batch_last_rule_on_a_toy():
    fast = vmap_batch_last(_toy, ("carry", "const", "shared"))
    a, b, c = jnp.ones(3), jnp.array([0.1, 0.2, 0.3]), jnp.linspace(0.0, 1.0, 4)
    for in_axes, args in (((0, None, None), (jnp.ones((2, 3)), b, c)), ((None, 0, None), (a, jnp.stack([b, 2 * b]), c)),
                          ((None, None, 0), (a, b, jnp.stack([c, -c])))):
        got, ref = jax.vmap(fast, in_axes)(*args), jax.vmap(_toy, in_axes)(*args)
        for k in ref:
            np.testing.assert_allclose(got[k], jnp.broadcast_to(ref[k], got[k].shape), rtol=1e-14)
        g = jax.grad(lambda *xs, ax=in_axes: jnp.sum(jax.vmap(fast, ax)(*xs)["x"] ** 2))(*args)
        g_ref = jax.grad(lambda *xs, ax=in_axes: jnp.sum(jax.vmap(_toy, ax)(*xs)["x"] ** 2))(*args)
        np.testing.assert_allclose(g, g_ref, rtol=1e-12)
    with pytest.raises(ValueError, match="kinds: each must be one of"):
        vmap_batch_last(_toy, ("carry", "loop"))


@pytest.mark.parametrize("n, size", [(7, 3), (6, 3), (2, 5)])
def test_groups_on_a_toy(n, size):
    grouped = vmap_in_chunks(lambda x, y: {"s": jnp.sin(x) * y, "y": y}, size)
    x = jnp.linspace(0.0, 1.0, n * 2).reshape(n, 2)
    out = jax.vmap(grouped, (0, None))(x, 3.0)
    np.testing.assert_array_equal(out["s"], jnp.sin(x) * 3.0)
    np.testing.assert_array_equal(out["y"], jnp.full((n,), 3.0))
    np.testing.assert_allclose(jax.jacfwd(lambda x: jax.vmap(grouped, (0, None))(x, 3.0)["s"])(x),
                               jax.jacfwd(lambda x: jnp.sin(x) * 3.0)(x), rtol=1e-15)
    with pytest.raises(ValueError, match="size: must be >= 1, got 0"):
        vmap_in_chunks(jnp.sin, 0)
