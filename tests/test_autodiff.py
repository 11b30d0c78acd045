"""Gradients against central differences, vmap against a loop, no retracing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from vbijax._simulate import _run

from finite_differences import assert_directional_derivative, unit

SMALL_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=12, damping_ratio=0.03)


@pytest.fixture(scope="module")
def small_beam():
    return vb.Beam.uniform(**SMALL_BEAM)


def _loss_factors(beam, veh, factors, contact=None):
    res = vb.simulate(beam.with_stiffness_factors(factors), veh, speed=12.0, dt=2e-3, contact=contact)
    return jnp.sum(res.vehicle_acceleration**2) * 2e-3


@pytest.mark.slow
@pytest.mark.parametrize("contact", [vb.LinearContact(), vb.SmoothContact()])
def test_gradient_wrt_stiffness_factors(small_beam, hc_vehicle, contact):
    f0 = vb.zone_factors(small_beam, 8.0, 12.0, 0.2)
    fun = jax.jit(lambda f: _loss_factors(small_beam, hc_vehicle, f, contact))
    g = np.asarray(jax.grad(fun)(f0))
    # Richardson-extrapolated central differences at h = 1e-3 (tests/finite_differences.py: the
    # bound is its truncation estimate plus 3·ρ·|f|/h for the forward model's round-off floor ρ).
    scale = float(np.max(np.abs(g)))
    for i in (0, 5, 9, int(np.argmax(np.abs(g)))):
        assert_directional_derivative(g[i], fun, f0, unit(f0, i), 1e-3, what=i, scale=scale)


@pytest.mark.slow
def test_gradient_wrt_vehicle_parameters(small_beam, hc_vehicle):
    names = ("body_mass", "front_suspension_stiffness", "rear_tyre_stiffness", "pitch_inertia")

    def fun(params):
        veh = vb.HalfCar(**{**{k: getattr(hc_vehicle, k) for k in hc_vehicle.__dataclass_fields__}, **params})
        res = vb.simulate(small_beam, veh, speed=12.0, dt=2e-3)
        return jnp.sum(res.vehicle_acceleration[:, :2] ** 2) * 2e-3 + jnp.sum(res.bridge_displacement(10.65) ** 2)

    p0 = {k: jnp.asarray(float(getattr(hc_vehicle, k))) for k in names}
    g = jax.jit(jax.grad(fun))(p0)
    f = jax.jit(fun)
    for k in names:
        x0 = float(p0[k])
        # One relative step of 1e-3 in each parameter (tests/finite_differences.py).
        assert_directional_derivative(g[k], lambda x, k=k: f({**p0, k: jnp.asarray(x)}), x0, 1.0, 1e-3 * x0, what=k)


@pytest.mark.slow
def test_gradient_wrt_speed(small_beam, hc_vehicle):
    def fun(speed):
        res = vb.simulate(small_beam, hc_vehicle, speed=speed, dt=2e-3, duration=2.5)
        return jnp.sum(res.bridge_displacement(10.65) ** 2)

    g = jax.grad(fun)(12.0)
    assert_directional_derivative(g, jax.jit(fun), 12.0, 1.0, 1e-2)


@pytest.mark.slow
def test_vmap_over_damage_equals_loop(small_beam, hc_vehicle):
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    factors = jnp.stack([1 - 0.4 * jax.random.uniform(k, (12,)) for k in keys])

    def acc(f):
        return vb.simulate(small_beam.with_stiffness_factors(f), hc_vehicle, speed=12.0, dt=2e-3).vehicle_acceleration

    batched = jax.vmap(acc)(factors)
    looped = jnp.stack([acc(f) for f in factors])
    # Different XLA programs (batched; unbatched at top level with vbijax's CPU options): round-off only.
    np.testing.assert_allclose(batched, looped, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(looped))))


@pytest.mark.slow
def test_vmap_over_speed_and_vehicle_mass(small_beam, hc_vehicle):
    import dataclasses

    speeds = jnp.array([8.0, 10.0, 12.0])
    masses = jnp.array([11000.0, 12404.0, 13000.0])

    def run(s, m):
        veh = dataclasses.replace(hc_vehicle, body_mass=m)
        return vb.simulate(small_beam, veh, speed=s, dt=2e-3, duration=3.4).bridge_displacement(10.65)

    batched = jax.vmap(run)(speeds, masses)
    for i in range(3):
        one = run(speeds[i], masses[i])
        np.testing.assert_allclose(batched[i], one, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(one))))


def test_second_call_does_not_retrace(small_beam, hc_vehicle):
    vb.simulate(small_beam, hc_vehicle, speed=12.0, dt=2e-3)
    before = _run._cache_size()
    for loss in (0.1, 0.3):
        f = vb.zone_factors(small_beam, 5.0, 9.0, loss)
        vb.simulate(small_beam.with_stiffness_factors(f), dataclasses_replace_mass(hc_vehicle, 12000.0 + loss),
                    speed=12.0, dt=2e-3)
    assert _run._cache_size() == before


_LOOP_KERNEL_SCRIPT = """
import os, sys
import jax
jax.config.update("jax_enable_x64", True)
if sys.argv[1] == "started":
    jax.numpy.ones(1).block_until_ready()
import vbijax as vb
print("FLAGS", repr(os.environ.get("XLA_FLAGS", "")))
beam = vb.Beam.uniform(length=20.0, E=2e11, I=0.05, mass_per_length=5000.0, n_elements=8)
car = vb.QuarterCar(body_mass=10000.0, axle_mass=700.0, suspension_stiffness=6e5, tyre_stiffness=2e6)

def loss(f):
    res = vb.simulate(beam.with_stiffness_factors(f), car, speed=10.0, dt=2e-3, checkpoint_every=1)
    return jax.numpy.sum(res.vehicle_acceleration ** 2)

# A plain jit, as a user writes it: the process's XLA options are all it gets.
text = jax.jit(jax.grad(loss)).lower(jax.numpy.ones(8)).compile().as_text()
# Forward and reverse time loops (their stacks have one row per step) as single-kernel calls.
print("KERNELS", sum("xla_cpu_small_call" in line and "[1000," in line for line in text.splitlines()))
print("YNN", any("ynn_fusion" in line for line in text.splitlines()))
from vbijax._simulate import auto_checkpoint
print("CHECKPOINT", auto_checkpoint(1000, 100))
"""


@pytest.mark.slow
@pytest.mark.parametrize("case", ["fresh", "started", "user_flags", "opt_out"])
def test_importing_vbijax_compiles_small_time_loops_as_single_kernels(case):
    import os
    import subprocess
    import sys

    env = {k: val for k, val in os.environ.items() if k not in ("XLA_FLAGS", "VBIJAX_KEEP_XLA_FLAGS")}
    if case == "user_flags":
        env["XLA_FLAGS"] = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"
    if case == "opt_out":
        env["VBIJAX_KEEP_XLA_FLAGS"] = "1"
    proc = subprocess.run([sys.executable, "-c", _LOOP_KERNEL_SCRIPT, case], capture_output=True, text=True,
                          timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if line.split(" ", 1)[0].isupper())
    from vbijax._xla_flags import NO_YNN_FLAG, SMALL_LOOP_FLAG

    # Single kernels: reverse mode in √n blocks by default; on the thunk runtime, per step.
    ours = f"{SMALL_LOOP_FLAG} {NO_YNN_FLAG}"
    expected = {"fresh": (repr(ours), "2", "32", "False"),
                # Too late: the backend read XLA_FLAGS before vbijax set them (the documented import order).
                "started": (repr(ours), "0", "32", "True"),
                # The user's backend options stay; the YNNPACK option is still added.
                "user_flags": (repr(f"{env.get('XLA_FLAGS')} {NO_YNN_FLAG}"), "0", "1", "False"),
                "opt_out": ("''", "0", "1", "True")}[case]
    assert (out["FLAGS"], out["KERNELS"], out["CHECKPOINT"], out["YNN"]) == expected


def dataclasses_replace_mass(veh, m):
    import dataclasses

    return dataclasses.replace(veh, body_mass=m)


def _eigh_output_shapes(fun, *args):
    text = str(jax.make_jaxpr(fun)(*args))
    return [line for line in text.splitlines() if "eigh[" in line]


@pytest.mark.slow
def test_undamaged_modes_are_constants_of_a_concrete_beam_and_computed_when_traced(small_beam, hc_vehicle):
    # The subspace step (4 modes, 16 vectors) starts from the undamaged modes, an eigensolve of
    # all 24 free DOFs: a program that closes over the beam gets them as constants, one that
    # takes the beam as an argument computes them; both give the same crossing.
    f0 = vb.zone_factors(small_beam, 8.0, 12.0, 0.2)

    def acc(beam, f):
        return vb.simulate(beam.with_stiffness_factors(f), hc_vehicle, speed=12.0, dt=2e-3, n_modes=4,
                           duration=2.0).vehicle_acceleration

    full = "f64[24,24]"
    assert not any(full in line for line in _eigh_output_shapes(lambda f: acc(small_beam, f), f0))
    assert any(full in line for line in _eigh_output_shapes(acc, small_beam, f0))
    closed, traced = jax.jit(lambda f: acc(small_beam, f))(f0), jax.jit(acc)(small_beam, f0)
    np.testing.assert_allclose(closed, traced, rtol=0, atol=1e-10 * float(jnp.max(jnp.abs(traced))))


@pytest.mark.slow
def test_gradient_wrt_flexural_rigidity_through_the_subspace_step(small_beam, hc_vehicle):
    # EI traced: the undamaged modes (subspace start, Rayleigh coefficients) are differentiated too.
    import dataclasses

    def loss(scale):
        beam = dataclasses.replace(small_beam, flexural_rigidity=small_beam.flexural_rigidity * scale)
        res = vb.simulate(beam, hc_vehicle, speed=12.0, dt=2e-3, n_modes=4)
        return jnp.sum(res.vehicle_acceleration**2) * 2e-3

    fun = jax.jit(loss)
    assert_directional_derivative(jax.grad(fun)(1.0), fun, 1.0, 1.0, 1e-3)
