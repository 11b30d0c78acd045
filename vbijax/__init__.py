"""vbijax — differentiable vehicle–bridge interaction on JAX.

Beam (Euler–Bernoulli, Hermite elements), vehicles (moving force, sprung
mass, quarter car, half car, generic linear), roads (smooth, profile, ISO
8608), contact (linear, smoothed unilateral) and HHT-α / Newmark time
integration in one differentiable, vmappable ``lax.scan``.
"""

from . import _xla_flags  # noqa: F401  first: adds XLA's options before anything starts JAX's backend
from ._beam import Beam, Support, zone_factors  # noqa: I001
from ._contact import ContactLaw, LinearContact, SmoothContact
from ._integrator import HHT, Integrator, Newmark
from ._modal_basis import auto_n_modes, resolve_n_modes
from ._road import ISO8608_GD, Profile, iso8608
from ._simulate import Result, check_lane, check_road_covers, simulate
from ._validate import check_int, require_x64
from ._spectrum import amplitude_spectrum, spectral_peak
from ._vehicle import (FullCar, HalfCar, LinearVehicle, MovingForce, MovingVehicle, QuarterCar, SprungMass, Vehicle,
                       step_count)

__version__ = "0.1.0"

__all__ = [
    "Beam", "Support", "zone_factors", "LinearContact", "SmoothContact", "HHT", "Newmark",
    "ISO8608_GD",
    "Profile", "iso8608", "Result", "simulate", "amplitude_spectrum", "spectral_peak", "HalfCar",
    "LinearVehicle", "MovingForce", "MovingVehicle", "QuarterCar", "SprungMass", "__version__",
    "check_road_covers", "check_lane", "step_count", "check_int", "require_x64", "Vehicle", "ContactLaw", "Integrator",
    "auto_n_modes", "resolve_n_modes", "FullCar",
]

# Scenario files, result files and figures (the user-facing side).
from ._io import (  # noqa: E402
    ResultFileError,
    archive_format,
    export_csv,
    load_archive,
    load_metadata,
    load_points,
    load_result,
    save_archive,
    save_result,
)
from ._plot import (  # noqa: E402
    plot_contact,
    plot_road,
    plot_spectra,
    plot_summary,
    plot_sweep,
    plot_time_histories,
    plot_verification,
    sweep_features,
)
from ._profile_file import read_profile  # noqa: E402
from ._scenario import Scenario, load_scenario, parse_scenario  # noqa: E402
from ._schema import ScenarioError  # noqa: E402
from ._sweep_plan import SweepPlan, load_sweep_plan, parse_sweep  # noqa: E402

__all__ += [
    "Scenario", "ScenarioError", "SweepPlan", "load_scenario", "parse_scenario", "load_sweep_plan", "parse_sweep",
    "read_profile", "ResultFileError", "save_result", "load_result", "load_metadata", "load_points", "export_csv",
    "save_archive", "load_archive", "archive_format", "plot_time_histories", "plot_spectra",
    "plot_contact", "plot_road", "plot_summary", "plot_sweep", "sweep_features", "plot_verification",
]

from ._road import RandomRoad  # noqa: E402
from ._saveat import CHANNELS, SaveAt  # noqa: E402
from ._sweep import load_sweep, sweep  # noqa: E402
from ._sweep_pool import shutdown_workers  # noqa: E402

__all__ += ["RandomRoad", "CHANNELS", "SaveAt", "load_sweep", "shutdown_workers", "sweep"]

# 3D decks.
from ._grillage import DeckSupport, Grillage  # noqa: E402
from ._modal_bridge import ModalBridge  # noqa: E402
from ._modal_bridge_file import read_modal_bridge  # noqa: E402

__all__ += ["DeckSupport", "Grillage", "ModalBridge", "read_modal_bridge"]

from ._section_forces import bending_moment, shear_force  # noqa: E402
from ._two_track import TwoTrackRoad, isotropic_coherence, iso8608_tracks  # noqa: E402

__all__ += ["bending_moment", "shear_force", "TwoTrackRoad", "isotropic_coherence", "iso8608_tracks"]

# The contact-point response, from a vehicle's accelerations.
from ._contact_point import contact_point_acceleration, contact_point_transfer, tyre_forces  # noqa: E402

__all__ += ["contact_point_acceleration", "contact_point_transfer", "tyre_forces"]
