"""float32 time stepping stays within 1 % of float64 on Abuodeh & Redmond's two cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vbijax as vb
from vbijax._verify import _seed_road


@pytest.mark.slow
@pytest.mark.parametrize("case", ["quarter", "half"])
def test_float32_within_one_percent_of_float64(case, qc_beam, hc_beam, hc_vehicle):
    if case == "quarter":
        beam, veh, road, mid = qc_beam, vb.SprungMass(1200.0, 5e5), None, 12.5
    else:
        beam, veh, road, mid = hc_beam, hc_vehicle, _seed_road(jax.random.PRNGKey(0)), 10.65
    r64 = vb.simulate(beam, veh, speed=10.0, dt=1e-3, road=road)
    r32 = vb.simulate(beam, veh, speed=10.0, dt=1e-3, road=road, dtype=jnp.float32)
    assert r32.vehicle_acceleration.dtype == jnp.float32
    pairs = [(r64.vehicle_acceleration, r32.vehicle_acceleration),
             (r64.bridge_acceleration(mid), r32.bridge_acceleration(mid)),
             (r64.bridge_displacement(mid), r32.bridge_displacement(mid)),
             (r64.contact_force, r32.contact_force)]
    for a, b in pairs:
        a, b = np.asarray(a), np.asarray(b, dtype=np.float64)
        # Measured ~1e-4: float32 round-off (6e-8) amplified over ~2700 steps.
        assert np.max(np.abs(a - b)) / np.max(np.abs(a)) < 1e-2
        assert np.max(np.abs(a - b)) / np.max(np.abs(a)) < 1e-3


def test_bad_dtype(qc_beam):
    with pytest.raises(ValueError, match="dtype: must be float64 or float32"):
        vb.simulate(qc_beam, vb.SprungMass(1200.0, 5e5), speed=10.0, dtype=jnp.int32)
