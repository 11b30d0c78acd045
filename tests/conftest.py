import os

# The suite is compile-bound (hundreds of small programs, most run once): XLA's CPU backend compiles
# them without LLVM's optimisation passes, which cuts compile time by about a quarter, and with its
# classic elemental emitters for fusions instead of the MLIR fusion emitters, which halves it again
# (a simulation 1.12 -> 0.54 s, a vmap of it 2.67 -> 1.50 s, its gradient 4.36 -> 3.29 s; same
# results, run times within 20 %). The programs (HLO, fusions, operation order) are the ones users run;
# only the machine code differs. A user's own XLA_FLAGS value wins; subprocess tests set their own
# environment.
# The flags as the user set them, kept in the environment by the first process (the xdist controller),
# whose changes the workers inherit.
_USER_XLA_FLAGS = os.environ.setdefault("VBIJAX_TESTS_USER_XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))

# Many tests compile the same programs (same shapes) in different worker processes, subprocesses
# and test modules: one compilation cache for the whole run lets each be compiled once (the fast
# tier measured 1:44 without, 1:23 with it, from an empty cache). It is the run's own directory,
# created by the first process (the xdist controller) and inherited by the workers and subprocesses
# through the environment; a user's own JAX_COMPILATION_CACHE_DIR wins.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    _cache = tempfile.mkdtemp(prefix="vbijax-test-jax-cache-")
    atexit.register(shutil.rmtree, _cache, True)
    os.environ.update(JAX_COMPILATION_CACHE_DIR=_cache, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                      JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")

# Sweeps run in their test's own process: pytest-xdist already keeps one test process per core, and
# worker processes per test would start JAX again for a few chunks each. tests/test_sweep_workers.py
# asks for them by name.
os.environ.setdefault("VBIJAX_SWEEP_WORKERS", "1")

from vbijax._xla_flags import jaxlib_at_least  # noqa: E402  (after the cache: it imports JAX)


def _with_options(flags: str, options: dict[str, str]) -> str:
    """``flags`` with each ``--option=value`` whose option they do not set already."""
    return " ".join([flags, *(f"--{k}={v}" for k, v in options.items() if k not in flags)]).strip()


# An XLA flag this jaxlib does not know would abort the process: the emitter option only where it exists.
_EMITTERS = {"xla_cpu_use_fusion_emitters": "false"} if jaxlib_at_least(0, 7) else {}
# Added to the flags of this process, which a subprocess may have set before it imports this module.
os.environ["XLA_FLAGS"] = _with_options(os.environ.get("XLA_FLAGS", ""),
                                        {"xla_backend_optimization_level": "0", **_EMITTERS})
#: XLA_FLAGS for the notebooks' kernels: the user's, with the emitter option only. They run as a user runs
#: them, with LLVM's optimisations: their loops run long enough that those pay (notebook 04: 37 s with, 42
#: without); the classic emitters still cut notebook 04 from 41 to 32 s and notebook 05 from 18 to 14 s.
NOTEBOOK_XLA_FLAGS = _with_options(_USER_XLA_FLAGS, _EMITTERS)

import jax  # noqa: E402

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


# A small identification model (12 elements): short runs, few unknowns, quick to compile.
SMALL_BEAM = dict(length=21.3, E=200e9, I=0.0842, mass_per_length=5600.0, damping_ratio=0.03)


@pytest.fixture(scope="session")
def small_beam():
    return vb.Beam.uniform(n_elements=12, **SMALL_BEAM)


@pytest.fixture(scope="session")
def small_record(small_beam, hc_vehicle):
    """One noisy pass (2 % of each channel's RMS, known) over a 30 % loss at 10–12.5 m, 2 ms samples."""
    import inverse

    f = vb.zone_factors(small_beam, start=10.0, end=12.5, loss=0.3)
    return inverse.synthetic_measurement(small_beam, hc_vehicle, 10.0, 2e-3, factors=f, noise=0.02,
                                         key=jax.random.PRNGKey(0), known_noise=True)


@pytest.fixture(scope="session")
def small_problem(small_beam, hc_vehicle, small_record):
    """One pass, four B-spline damage weights, the L2 prior: a small identification objective."""
    import inverse

    return inverse.build_problem(small_beam, hc_vehicle, [small_record],
                                 basis=inverse.DamageBasis.bsplines(small_beam, n_basis=4),
                                 regularisation=inverse.Regularisation(l2=1.0),
                                 model=inverse.ModelSettings(dt=small_record.dt, n_modes=None))


def identification_at(problem, posterior=None, damage=None):
    """An ``inverse.Identification`` of ``problem`` at natural damage weights ``damage`` (default zero:
    healthy), built without a fit: for the checks and read-outs that need only the problem and a point."""
    import inverse

    n = problem.beam.n_elements
    damage = np.zeros(problem.basis.n_basis) if damage is None else np.asarray(damage, float)
    factors = np.asarray(problem.factors({"damage": damage}))
    return inverse.Identification(
        stiffness_factors=factors, std=None, lower=None, upper=None, level=None, history=np.zeros(1),
        start_histories=np.zeros((1, 1)), objective=0.0, vehicles=(), vehicle_estimates=(), road=None,
        road_std=None, noise=tuple(problem.sigmas), chi2_per_datum=(1.0,), element_length=problem.beam.length / n,
        threshold=0.05, converged=True, n_iterations=0, elapsed=0.0, params={"damage": damage},
        posterior=posterior, problem=problem)
