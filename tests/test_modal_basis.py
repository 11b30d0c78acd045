"""``n_modes``: the "auto" rule, ints, None, and what is refused."""

import jax
import numpy as np
import pytest
from conftest import SMALL_BEAM

import vbijax as vb
from vbijax._modal_basis import AUTO_FREQUENCY, AUTO_STEP_PRODUCT, resolve_n_modes


@pytest.mark.parametrize("n_elements, dt", [(12, 1e-3), (50, 2e-3), (50, 1e-3), (50, 5e-4), (50, 2.5e-4)])
def test_auto_keeps_every_mode_up_to_the_cutoff(n_elements, dt):
    beam = vb.Beam.uniform(n_elements=n_elements, **SMALL_BEAM)
    freq = np.asarray(beam.natural_frequencies())
    cutoff = max(AUTO_FREQUENCY, AUTO_STEP_PRODUCT / dt)
    n = vb.auto_n_modes(beam, dt)
    assert freq[n - 1] <= cutoff and (n == freq.size or freq[n] > cutoff)
    # Damage lowers the frequencies; the count is the undamaged beam's, so a vmap over damage keeps one size.
    assert vb.auto_n_modes(beam.with_stiffness_factors(np.full(n_elements, 0.5)), dt) == n


def test_int_none_and_auto_resolve_to_the_basis_the_run_keeps(small_beam, hc_vehicle):
    n_free = small_beam.free_dofs.size
    assert resolve_n_modes(None, small_beam, 1e-3) is None
    assert resolve_n_modes(n_free, small_beam, 1e-3) is None  # all of them
    assert resolve_n_modes(5, small_beam, 1e-3) == 5
    res = vb.simulate(small_beam, hc_vehicle, speed=12.0, dt=2e-3)
    assert res.modal_stiffness.shape == (vb.auto_n_modes(small_beam, 2e-3),)


@pytest.mark.parametrize("value, message", [
    (0, "n_modes: must be an integer >= 1, got 0"),
    (25, "n_modes: must be <= 24"),
    ("most", "n_modes: must be an int in \\[1, 24\\], None \\(all modes\\) or 'auto', got 'most'"),
    (2.0, "n_modes: must be an integer >= 1, got 2.0"),
])
def test_bad_n_modes_name_the_field(small_beam, hc_vehicle, value, message):
    with pytest.raises(ValueError, match=message):
        vb.simulate(small_beam, hc_vehicle, speed=10.0, n_modes=value)


def test_auto_under_a_trace_of_the_beam_asks_for_an_int(hc_vehicle):
    def run(ei):
        beam = vb.Beam.from_elements(21.3, ei * np.ones(12), 5600.0, 0.03)
        return vb.simulate(beam, hc_vehicle, speed=10.0, duration=2.0).vehicle_acceleration

    with pytest.raises(ValueError, match="n_modes: 'auto' counts the modes of the concrete undamaged beam"):
        jax.jit(run)(200e9 * 0.0842)
