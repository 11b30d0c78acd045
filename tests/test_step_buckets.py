"""Step-count buckets of an eager simulate (vbijax._step_buckets).

The buckets' arithmetic; the first step count of a program runs exactly, a
second on its bucket, and that equals the exact-length program (the steps
it keeps are computed by the same operations); a loop over speeds compiles
once plus once per bucket; under a caller's trace the run keeps its own
length.
"""

import collections

import jax
import numpy as np
import pytest
from conftest import HC_VEHICLE

import vbijax as vb
from vbijax import _simulate, _step_buckets
from vbijax._beam import undamaged_eigen
from vbijax._step_buckets import BUCKETS_PER_OCTAVE, TIME_FIELDS, bucket_steps


def test_buckets_are_three_significant_bits():
    n = np.arange(1, 70000)
    b = np.array([bucket_steps(int(k)) for k in n])
    assert np.all(b >= n) and np.all(b[n <= 8] == n[n <= 8])
    assert np.all(b < 1.25 * n + 1e-9)  # m·2^e with m ∈ {4..7}: at most a quarter more
    for e in range(4, 16):
        octave = b[(n >= 2**e) & (n < 2 ** (e + 1))]
        assert len(np.unique(octave)) == BUCKETS_PER_OCTAVE + (octave.max() == 2 ** (e + 1))


def _exact(beam, car, speed, dt, road, n_steps, n_modes):
    """The run on its own step count: ``_run`` called as a caller's trace would call it."""
    moving = _simulate._vehicles(car, speed, 0.0, 0.0)
    return _simulate._run(beam, moving, road, vb.LinearContact(), np.float64(dt), np.float64(9.81),
                          undamaged_eigen(beam), np.zeros(0), np.zeros(0), None, integrator=vb.HHT(),
                          n_steps=n_steps, n_modes=n_modes, static_correction=True)


@pytest.fixture
def fresh_buckets(monkeypatch):
    """No program met before: the test's first step count is the first of its program."""
    monkeypatch.setattr(_step_buckets, "_FIRST", collections.OrderedDict())


@pytest.mark.slow
def test_an_eager_run_on_a_bucket_is_the_run_of_its_own_length(small_beam, fresh_buckets):
    car = vb.HalfCar(**HC_VEHICLE)
    road = vb.iso8608(jax.random.PRNGKey(2), "A", length=small_beam.length + 14.0, start=-7.0)
    dt = 2e-3
    first = vb.simulate(small_beam, car, speed=10.0, dt=dt, road=road)  # exactly: the program's first count
    assert len(_step_buckets._FIRST) == 1 and list(_step_buckets._FIRST.values()) == [first.t.shape[0] - 1]
    res = vb.simulate(small_beam, car, speed=12.0, dt=dt, road=road)  # on its bucket
    n = res.t.shape[0] - 1
    assert bucket_steps(n) > n  # the case under test: extra steps run, then trimmed
    ref = _exact(small_beam, car, 12.0, dt, road, n, vb.auto_n_modes(small_beam, dt))
    np.testing.assert_array_equal(res.t, ref.t)
    for name in TIME_FIELDS:
        if getattr(ref, name) is None:  # the section forces of a run without sections
            assert getattr(res, name) is None, name
            continue
        got, want = np.asarray(getattr(res, name)), np.asarray(getattr(ref, name))
        assert got.shape == want.shape, name
        # The same operations step for step (measured bit-identical); a few ulps allowed.
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * max(float(np.max(np.abs(want), initial=0)), 1e-300),
                                   err_msg=name)
    # Channel dictionaries are trimmed the same way.
    out = vb.simulate(small_beam, car, speed=12.0, dt=dt, road=road,
                      saveat=vb.SaveAt(channels=("vehicle_acceleration", "midspan_acceleration")))
    assert out["t"].shape == (n + 1,) and out["vehicle_acceleration"].shape == (n + 1, 4)
    np.testing.assert_allclose(out["vehicle_acceleration"], ref.vehicle_acceleration, rtol=0,
                               atol=1e-13 * float(np.max(np.abs(ref.vehicle_acceleration))))


def test_under_a_trace_the_run_keeps_its_own_length(small_beam):
    car = vb.HalfCar(**HC_VEHICLE)
    eager = vb.simulate(small_beam, car, speed=12.0, dt=2e-3)
    n = eager.t.shape[0] - 1
    jaxpr = str(jax.make_jaxpr(lambda: vb.simulate(small_beam, car, speed=12.0, dt=2e-3))())
    assert f"length={n}" in jaxpr and f"length={bucket_steps(n)}" not in jaxpr
    traced = jax.jit(lambda f: vb.simulate(small_beam.with_stiffness_factors(f), car, speed=12.0, dt=2e-3))(
        np.ones(small_beam.n_elements))
    assert traced.t.shape == eager.t.shape


@pytest.mark.slow
def test_a_loop_over_twenty_speeds_compiles_once_per_bucket(small_beam, fresh_buckets):
    car = vb.HalfCar(**HC_VEHICLE)
    counts, seen = set(), set()
    speeds = np.linspace(8.0, 16.0, 20)  # crossing times over a factor of two
    vb.simulate(small_beam, car, speed=float(speeds[0]), dt=2e-3)  # the program's first count: exactly
    for speed in speeds[1:]:
        before = _simulate._run._cache_size()
        n = vb.simulate(small_beam, car, speed=float(speed), dt=2e-3).t.shape[0] - 1
        compiled = _simulate._run._cache_size() - before
        # A bucket already run compiles nothing; a new one at most once (another test may have run it).
        assert compiled == 0 if bucket_steps(n) in seen else compiled <= 1
        counts.add(n)
        seen.add(bucket_steps(n))
    assert len(counts) == 19  # every speed its own step count
    assert len(seen) <= BUCKETS_PER_OCTAVE + 1
