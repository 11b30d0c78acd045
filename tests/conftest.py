import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import vbijax as vb  # noqa: E402

# Verification cases (Abuodeh & Redmond; Yang, Lin & Yau 2004; Locke).
QC_BEAM = dict(length=25.0, E=2.75e10, I=0.12, mass_per_length=4800.0, n_elements=50)
HC_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, n_elements=50, damping_ratio=0.03)
HC_VEHICLE = dict(
    body_mass=12404.0, pitch_inertia=172160.0, front_axle_mass=725.4, rear_axle_mass=725.4,
    front_suspension_stiffness=727812.0, rear_suspension_stiffness=1969034.0,
    front_tyre_stiffness=1972900.0, rear_tyre_stiffness=4735000.0, front_distance=3.0, rear_distance=3.0,
)


@pytest.fixture(scope="session")
def qc_beam():
    return vb.Beam.uniform(**QC_BEAM)


@pytest.fixture(scope="session")
def hc_beam():
    return vb.Beam.uniform(**HC_BEAM)


@pytest.fixture(scope="session")
def hc_vehicle():
    return vb.HalfCar(**HC_VEHICLE)


@pytest.fixture(scope="session")
def reference():
    from pathlib import Path

    return dict(np.load(Path(__file__).parent / "data" / "vbi2d_quarter_car.npz"))
