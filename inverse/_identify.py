"""``identify``: the damage field (and nuisance unknowns) fitted to measured passes.

A composition of public stages, each usable on its own:
``build_problem`` (inputs checked, records on the model grid, weights and
priors) → ``calibrate`` (vehicle and road unknowns, bridge held healthy) →
``fit`` (every start at once) → ``fit_discrepancy`` (the model error the
noise does not explain, estimated and added to the likelihood) → ``refit_zones`` (the zones' losses without
the sparsity prior's shrinkage) → ``laplace`` (the Gauss–Newton posterior)
→ ``summarise`` (χ², diagnostics, the ``Identification``).
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import vbijax as vb

from . import _fit as stages
from ._loss import Misfit
from ._optimise import Optimiser
from ._parametrisation import DamageBasis, Regularisation
from ._decision import check_threshold
from ._diagnostics import IdentificationWarning, noise_estimate_warnings
from ._discrepancy import Discrepancy
from ._model_error import fit_discrepancy, with_discrepancy
from ._problem import ModelSettings, build_problem, checked, measurement_list
from ._result import Identification
from ._summary import summarise
from ._uncertainty import laplace
from ._unknowns import VehicleEstimate


def _check_level(level):
    if level is None:
        return None
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < level < 1.0:
        raise ValueError(f"level: must lie in (0, 1) or be None, got {level!r}")
    return float(level)


def identify(
    beam: vb.Beam,
    vehicle,
    measurements,
    road=None,
    *,
    basis: DamageBasis | None = None,
    regularisation: Regularisation | None = None,
    vehicle_estimate: VehicleEstimate | None = None,
    model: ModelSettings | None = None,
    misfit: Misfit | None = None,
    optimiser: Optimiser | None = None,
    discrepancy: Discrepancy | None = Discrepancy(),
    threshold: float = 0.05,
    level: float | None = 0.9,
    calibrate: bool = True,
    refit: bool = True,
    progress: bool = True,
) -> Identification:
    """Identify the stiffness factors of ``beam`` from measured vehicle accelerations.

    ``beam``: the healthy identification model (``vbijax.Beam``);
    ``vehicle``: the vehicle of every pass, or one per measurement;
    ``measurements``: ``inverse.Measurement`` s, one per pass; ``road``:
    ``None`` (smooth), a known ``vbijax.Profile`` or an
    ``inverse.RoadEstimate``. One setting object per concern (each default
    documented on its class): ``basis`` (``inverse.DamageBasis``, the damage
    field and its bounds), ``regularisation``, ``vehicle_estimate``,
    ``model`` (``inverse.ModelSettings``: model step, modes, integrator,
    contact), ``misfit`` and ``optimiser`` (``inverse.Optimiser``, with the
    number of starts), ``discrepancy`` (``inverse.Discrepancy``: the model
    discrepancy estimated where the noise does not explain the residuals;
    ``None`` for a likelihood of the noise alone). ``threshold``: EI loss that defines a zone
    (``Identification.zones``; the refit releases losses above half of it). ``level``: level of the Laplace
    intervals, ``None`` for none. ``calibrate``: with vehicle or road
    unknowns, fit them alone first (``inverse.calibrate``). ``refit``: refit
    the zones found without their sparsity weight (``inverse.refit_zones``).

    Returns an ``inverse.Identification``; what its checks found is in
    ``result.warnings`` and issued as ``IdentificationWarning`` s.
    """
    t0 = time.perf_counter()
    threshold = check_threshold(threshold)
    level = _check_level(level)
    optimiser = checked("optimiser", optimiser, Optimiser, Optimiser())
    problem = build_problem(beam, vehicle, measurements, road, basis=basis, regularisation=regularisation,
                            vehicle_estimate=vehicle_estimate, model=model, misfit=misfit)
    if discrepancy is not None:
        problem = with_discrepancy(problem, discrepancy)  # zero leaves now: one compiled step for every stage
    done = []
    start = None
    if calibrate and stages.nuisance_start(problem):
        start = stages.calibrate(problem, optimiser, progress=progress)
        done.append(start)
    result = stages.fit(problem, optimiser, start=start, progress=progress)
    if discrepancy is not None:
        problem, result = fit_discrepancy(problem, result, discrepancy, progress=progress)
    if refit:
        problem, result = stages.refit_zones(problem, result, threshold, progress=progress)
    done.append(result)
    posterior = None
    if level is not None:
        posterior = laplace(problem, problem.natural_from_free(result.free), level=level)
    result = summarise(problem, done, posterior, threshold=threshold, level=level,
                       elapsed=time.perf_counter() - t0)
    noisy = noise_estimate_warnings(measurement_list(measurements))
    for finding in noisy:
        warnings.warn(finding, IdentificationWarning, stacklevel=2)
    return dataclasses.replace(result, warnings=result.warnings + tuple(noisy)) if noisy else result
