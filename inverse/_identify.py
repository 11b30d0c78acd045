"""``identify``: fit the damage field (and nuisance unknowns) to measured passes.

Steps: check the inputs eagerly; resample every record to the model step and
cut it to the window that record and model both cover; weight each channel
by its noise level; with vehicle or road unknowns, calibrate them first with
the bridge held healthy; minimise ½χ² + penalties from several starts at once
(``inverse._optimise``); take the best start; approximate the posterior
there (``inverse._uncertainty``).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

import vbijax as vb

from ._diagnostics import IdentificationWarning, diagnose
from ._loss import Misfit, PassInfo, Problem, objective, pass_groups
from ._measurement import Measurement
from ._optimise import Optimizer, flatten, minimise
from ._parametrisation import DamageBasis, Regularisation, _check_bounds
from ._observation import default_model_step, logger_taps
from ._result import Identification, find_zones
from ._uncertainty import gauss_newton, inverse_sqrt, laplace

#: Default damage prior: each element's loss ~ N(0, 0.2²) (a 30 % loss is 1.5 σ of one element; the
#: data of a zone's several elements outweigh it), plus a
#: total-variation term that favours piecewise-constant fields (a zone is a run of equal losses),
#: plus a sparsity weight of 50 per unit loss (an exponential prior, mean loss 2 %): with the road
#: unknown, a 30 % loss over 2.5 m and a 9 % loss over the whole span fit the 0–8 Hz data of the
#: verification benchmark equally well (½χ² 99.8 against 101.1, the road re-fitted to each), and without
#: it the L2 and TV terms prefer the uniform softening; with it the loss gathers at the zone
#: (8.95–12.78 m, 21 %, in the benchmark; smooth-road and known-road cases unchanged). The refit of
#: ``identify`` then lifts the weight on the zone. On the verification half-car with one unknown per
#: element it fits three noisy passes to χ² ≈ 1.05–1.12 per datum, where ten quadratic B-splines
#: leave χ² ≈ 7–26 (they cannot represent a 2.5 m zone).
DEFAULT_REGULARISATION = Regularisation(l2=25.0, tv=20.0, l1=50.0)
#: Bridge modes of the identification model (see ``n_modes`` in ``identify``).
DEFAULT_N_MODES = 24


def _best_start(trace) -> int:
    """Index of the start with the lowest finite final objective."""
    return int(np.argmin(np.where(np.isfinite(trace.values), trace.values, np.inf)))


#: Elements added on each side of a found zone before its refit (the sparse fit tends to
#: concentrate a zone's loss on its core).
REFIT_MARGIN = 2


def _released_elements(problem: Problem, free: dict, threshold: float):
    """Elements of the zones found at ``free`` (each widened by ``REFIT_MARGIN`` elements), or ``None``.

    ``None`` when the regularisation has no sparsity weight or no element's
    loss exceeds ``threshold``: there is nothing to refit.
    """
    if problem.sparsity is None or not np.any(np.asarray(problem.sparsity) > 0):
        return None
    factors = np.asarray(problem.factors(problem.natural_from_free(free)))
    n = factors.size
    zones = find_zones(factors, float(n), threshold)  # on a unit element length: ends are element indices
    if not zones:
        return None
    out = np.zeros(n, bool)
    for a, b, _ in zones:
        out[max(round(a) - REFIT_MARGIN, 0): min(round(b) + REFIT_MARGIN, n)] = True
    return out


def _model_step(dt, measurements, items, vehicles, length: float, integrator) -> float:
    """The model's integration step (s): ``dt`` checked, or by default ``default_model_step``'s accuracy rule."""
    if dt is not None:
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite number > 0 (s), got {dt!r}")
        return dt
    highest = max(float(np.max(np.asarray(v.natural_frequencies()))) for v in vehicles)
    duration = max(crossing_time(length, v, m.speed) for m, v in zip(measurements, items))
    return default_model_step([m.dt for m in measurements], highest, duration, integrator)


def _on_model_grid(m: Measurement, dt: float, where: str):
    """``(record, stride, taps)``: how pass ``m`` is compared with a model stepped at ``dt`` (s).

    A record sampled every ``stride`` model steps (a whole number) is kept
    as it is and the model's response filtered and sampled like it
    (``inverse._observation``); a record finer than the model step is
    resampled to it (anti-aliased) and compared step by step.
    """
    ratio = m.dt / dt
    if ratio < 1.0 - 1e-9:
        try:
            return m.resample(dt), 1, None
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
    stride = round(ratio)
    if abs(ratio - stride) > 1e-6 * ratio:
        finer = m.dt / math.ceil(ratio)
        raise ValueError(f"{where}.dt: the record's step {m.dt:g} s is not a whole multiple of the model step "
                         f"dt = {dt:g} s; give a model dt that divides it (e.g. {finer:g} s) or one >= {m.dt:g} s")
    at_nyquist = m.cutoff is None or m.cutoff >= 0.5 / dt * (1.0 - 1e-9)
    taps = None if stride == 1 and at_nyquist else logger_taps(m.cutoff, dt)
    return m, stride, taps


def crossing_time(beam_length: float, vehicle, speed: float) -> float:
    """Time (s) from the first axle at the left support to the last axle leaving the span."""
    return vb.MovingVehicle(vehicle, float(speed)).exit_time(beam_length)


def _vehicles_per_pass(vehicle, n: int) -> list:
    if isinstance(vehicle, Sequence) and not isinstance(vehicle, str):
        items = list(vehicle)
        if len(items) != n:
            raise ValueError(f"vehicle: give one vehicle for all passes or one per measurement ({n}), "
                             f"got {len(items)}")
    else:
        items = [vehicle] * n
    for i, v in enumerate(items):
        if not hasattr(v, "as_linear") or not hasattr(v, "offsets"):
            raise ValueError(f"vehicle[{i}]: must be a vbijax vehicle (e.g. vb.HalfCar), got {type(v).__name__}")
        if not tuple(getattr(v, "dof_names", ())):
            raise ValueError(f"vehicle[{i}]: {type(v).__name__} has no degrees of freedom to measure")
        if isinstance(v, vb.MovingVehicle):
            raise ValueError(f"vehicle[{i}]: give the vehicle itself; the speed comes from the measurement")
    return items


def _distinct(items: list):
    """Distinct vehicles by identity and each pass's index into them."""
    uniq, index = [], []
    for v in items:
        for k, u in enumerate(uniq):
            if u is v:
                index.append(k)
                break
        else:
            uniq.append(v)
            index.append(len(uniq) - 1)
    return uniq, index


def identify(
    beam: vb.Beam,
    vehicle,
    measurements,
    road=None,
    *,
    basis: DamageBasis | None = None,
    bounds=None,
    regularisation: Regularisation | None = None,
    vehicle_estimate=None,
    dt: float | None = None,
    n_modes: int | None | str = "auto",
    misfit: Misfit | str = "time",
    band=None,
    optimizer: Optimizer | str = "lbfgs",
    max_iter: int | None = None,
    tol: float | None = None,
    n_starts: int = 3,
    threshold: float = 0.05,
    uncertainty: bool = True,
    level: float = 0.9,
    integrator=None,
    contact=None,
    calibrate: bool = True,
    refit: bool = True,
    progress: bool = True,
) -> Identification:
    """Identify the stiffness factors of ``beam`` from measured vehicle accelerations.

    ``beam``: the healthy identification model (``vbijax.Beam``).
    ``vehicle``: the vehicle of every pass, or a sequence with one per
    measurement (passes given the same object share estimated parameters).
    ``measurements``: ``inverse.Measurement`` s (one per pass; several
    speeds and/or vehicles). ``road``: ``None`` (smooth), a known
    ``vbijax.Profile``, or ``inverse.RoadEstimate`` to estimate
    the profile jointly. ``vehicle_estimate``: ``inverse.VehicleEstimate``
    or a tuple of field names to estimate jointly (prior ±10 %).

    Damage parametrisation ``basis`` (default: one factor per element,
    ``DamageBasis.elements``) with factors in ``bounds`` = (f_min, 1)
    (default (0.05, 1)); ``regularisation`` (default L2 towards healthy,
    prior std 0.2 per element loss, total variation 20 and sparsity 50, see
    ``DEFAULT_REGULARISATION``). Model: ``dt`` (s), the model's integration
    step, apart from the records' steps: a record sampled every ``k`` model
    steps (``k`` whole) is compared at its own sample times with the model's
    response filtered as its logger filtered it (``Measurement.cutoff``), a
    record finer than ``dt`` is resampled to it; default: the largest step
    that divides every record's step and keeps the phase drift of the
    vehicle's highest mode over the crossing within
    ``inverse._observation.PHASE_DRIFT`` rad. ``n_modes`` (default ``"auto"``: 24, or every
    mode of a beam with fewer free DOFs; a truncated
    modal basis, several times faster than all modes; with 12 modes the
    truncation error of the static deflection near the supports is fitted
    by spurious losses of 20 % in the end elements, with 24 it stays near
    the 5 % threshold; ``None`` = all modes), ``integrator``/``contact`` as in ``vbijax.simulate``. ``misfit``:
    ``"time"``, ``"frequency"`` (with ``band`` (f_low, f_high) Hz) or a
    ``inverse.Misfit``. ``optimizer``: ``"lbfgs"``, ``"adam"`` or an
    ``inverse.Optimizer`` (``max_iter``/``tol`` override its fields);
    ``n_starts`` starts run in parallel (near-healthy, then single bumps
    spread over the span). ``threshold``: EI loss defining zones.
    ``uncertainty``: compute the Laplace intervals of ``level``.
    ``calibrate``: with vehicle or road unknowns, first fit them alone with
    the bridge held healthy, then everything jointly from there.
    ``refit``: when the regularisation has a sparsity weight ``l1`` (the
    default does), fit once more from the optimum with that weight removed
    on the zones found (each widened by two elements): the sparse fit
    locates, the refit sizes the losses without the prior's shrinkage
    (a relaxed, two-stage estimate; the weight stays elsewhere, and the
    intervals are those of the refit). The refit's iterations follow the
    first fit's in ``result.history``; where it starts, the objective may
    step up once (released elements start again from a 1 % loss).

    Returns an ``inverse.Identification``.
    """
    t0 = time.perf_counter()
    vb.require_x64("identify")
    if not isinstance(beam, vb.Beam):
        raise ValueError(f"beam: must be a vb.Beam, got {type(beam).__name__}")
    if not np.allclose(np.asarray(beam.stiffness_factors), 1.0):
        raise ValueError("beam: the identification model must be the healthy beam (stiffness_factors all 1); "
                         "the damage is what identify estimates")
    if isinstance(measurements, Measurement):
        measurements = [measurements]
    if not isinstance(measurements, Sequence) or isinstance(measurements, str):
        raise ValueError(f"measurements: must be a sequence of inverse.Measurement, got {type(measurements).__name__}")
    measurements = list(measurements)
    if not measurements:
        raise ValueError("measurements: zero passes; give at least one inverse.Measurement")
    for i, m in enumerate(measurements):
        if not isinstance(m, Measurement):
            raise ValueError(f"measurements[{i}]: must be an inverse.Measurement, got {type(m).__name__}")
    items = _vehicles_per_pass(vehicle, len(measurements))
    uniq, index = _distinct(items)

    # ---------------------------------------------------------- model grid
    integrator = vb.HHT() if integrator is None else integrator
    dt = _model_step(dt, measurements, items, uniq, float(beam.length), integrator)
    if n_modes == "auto":
        n_modes = min(DEFAULT_N_MODES, int(beam.free_dofs.size))
    if n_modes is not None:
        vb.check_int("n_modes", n_modes, 1)
        if n_modes > beam.free_dofs.size:
            raise ValueError(f"n_modes: must be <= {beam.free_dofs.size} (free DOFs of the beam), got {n_modes}")
    L = float(beam.length)
    max_offset = max(float(np.max(np.asarray(v.offsets(), float))) for v in uniq)

    passes, records, sigmas, given = [], [], [], []
    for i, (m, v) in enumerate(zip(measurements, items)):
        where = f"measurements[{i}]"
        cols = m.channel_indices(v.dof_names, where=where)
        crossing = crossing_time(L, v, m.speed)
        rec, stride, taps = _on_model_grid(m, dt, where)
        rec.check_covers(crossing, where=where)
        steps = vb.step_count(crossing, dt)
        n = min(rec.n_samples, steps // stride + 1)
        passes.append(PassInfo(m.speed, index[i], cols, n, steps * dt, stride, taps))
        records.append(np.asarray(rec.vehicle_acceleration[:n]))
        sigmas.append(np.asarray(rec.noise_level(), float))
        given.append(rec.noise_known)

    # ------------------------------------------------------------ unknowns
    if basis is None:
        lo = 0.05 if bounds is None else _check_bounds(bounds)
        basis = DamageBasis.elements(beam, bounds=(lo, 1.0))
    else:
        if not isinstance(basis, DamageBasis):
            raise ValueError(f"basis: must be an inverse.DamageBasis, got {type(basis).__name__}")
        if bounds is not None:
            raise ValueError("bounds: give the bounds to the DamageBasis constructor when passing basis=")
        if basis.n_elements != beam.n_elements:
            raise ValueError(f"basis: built for {basis.n_elements} elements, the beam has {beam.n_elements}")
    regularisation = DEFAULT_REGULARISATION if regularisation is None else regularisation
    if not isinstance(regularisation, Regularisation):
        raise ValueError(f"regularisation: must be an inverse.Regularisation, got {type(regularisation).__name__}")

    from ._unknowns import RoadEstimate, VehicleEstimate

    if vehicle_estimate is not None and not isinstance(vehicle_estimate, VehicleEstimate):
        if isinstance(vehicle_estimate, str):
            vehicle_estimate = (vehicle_estimate,)
        vehicle_estimate = VehicleEstimate(tuple(vehicle_estimate))
    nominal = None
    if vehicle_estimate is not None:
        nominal = np.stack([vehicle_estimate.nominal(v) for v in uniq])

    road_estimate, stations, known_road = None, None, None
    if isinstance(road, RoadEstimate):
        road_estimate = road
        stations = road.stations(L, max_offset)
        if stations[0] > -max_offset + 1e-9 or stations[-1] < L + max_offset - 1e-9:
            raise ValueError(f"road: RoadEstimate stations [{stations[0]:g}, {stations[-1]:g}] m do not cover the "
                             f"crossing [{-max_offset:g}, {L + max_offset:g}] m")
    elif isinstance(road, vb.Profile):
        # Over each pass's compared crossing (the model itself runs a group's longest one).
        for m, v in zip(measurements, items):
            vb.check_road_covers(road, [vb.MovingVehicle(v, m.speed)], crossing_time(L, v, m.speed))
        known_road = road
    elif road is not None:
        raise ValueError(f"road: must be None (smooth), a vb.Profile or an inverse.RoadEstimate, "
                         f"got {type(road).__name__}")

    if isinstance(misfit, str):
        misfit = Misfit(misfit, band)
    elif not isinstance(misfit, Misfit):
        raise ValueError(f"misfit: must be 'time', 'frequency' or an inverse.Misfit, got {misfit!r}")
    elif band is not None:
        raise ValueError("band: give it inside the Misfit when passing misfit=Misfit(...)")
    if misfit.domain == "time" and misfit.band is not None:
        raise ValueError("band: only used with misfit='frequency'")
    for info in passes:
        if misfit.domain == "frequency":
            misfit.bins(info.n, dt * info.stride)  # raises if the band holds no bin

    if isinstance(optimizer, str):
        optimizer = Optimizer(optimizer)
    if not isinstance(optimizer, Optimizer):
        raise ValueError(f"optimizer: must be 'lbfgs', 'adam' or an inverse.Optimizer, got {optimizer!r}")
    changes = {k: val for k, val in (("max_iter", max_iter), ("tol", tol)) if val is not None}
    if changes:
        optimizer = dataclasses.replace(optimizer, **changes)
    n_starts = vb.check_int("n_starts", n_starts, 1)
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold: must lie in (0, 1) (an EI loss), got {threshold!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: must lie in (0, 1), got {level!r}")
    contact = vb.LinearContact() if contact is None else contact

    problem = Problem(
        beam=beam, vehicles=tuple(uniq), road=known_road, records=tuple(records), sigmas=tuple(sigmas),
        basis=basis, vehicle_nominal=nominal, road_stations=stations, passes=tuple(passes),
        groups=pass_groups(passes, uniq), misfit=misfit,
        regularisation=regularisation, vehicle_estimate=vehicle_estimate, road_estimate=road_estimate, dt=dt,
        n_modes=n_modes, integrator=integrator, contact=contact,
        sparsity=jnp.asarray(regularisation.sparsity(beam.n_elements)),
    )

    # ------------------------------------------------------------ starts
    nuisance, stages = {}, {}
    if vehicle_estimate is not None:
        nuisance["vehicle"] = jnp.zeros((len(uniq), len(vehicle_estimate.names)))
    if road_estimate is not None:
        nuisance["road"] = jnp.zeros(stations.size)
    healthy = basis.initial(0.01)
    if nuisance and calibrate:
        # Stage 1: the vehicle and road unknowns alone, the bridge held healthy. Started
        # jointly from the nominal vehicle, the damage field absorbs the vehicle error
        # first (every element loses stiffness to mimic a softer suspension) and L-BFGS
        # stalls in that local minimum; a calibrated vehicle leaves only the damage.
        # The damage is held by a preconditioner that is zero on it, and the stage runs
        # as the first of the fit's starts (the others inactive), so that it runs the
        # fit's compiled step instead of compiling its own.
        x_cal = {"damage": healthy, **nuisance}
        h_nat, slices, _, _, _ = gauss_newton(problem, problem.natural_from_free(x_cal))
        n_damage = slices["damage"].stop  # "damage" sorts first among the keys
        c = np.zeros_like(h_nat)
        c[n_damage:, n_damage:] = inverse_sqrt(h_nat[n_damage:, n_damage:])
        stage = minimise(objective, problem, {k: jnp.stack([v] * n_starts) for k, v in x_cal.items()}, optimizer,
                         precondition=(x_cal, c), active=[True] + [False] * (n_starts - 1), progress=progress,
                         desc="calibrate")
        nuisance = {k: v[0] for k, v in stage.params.items() if k != "damage"}
        stages["calibration"] = (bool(stage.converged[0]), int(stage.iterations[0]), optimizer.max_iter)
    bumps = [None] + [int(round((j - 0.5) * basis.n_basis / (n_starts - 1))) for j in range(1, n_starts)]
    damage0 = jnp.stack([basis.initial(0.01, bump=b) for b in bumps])
    params0 = {"damage": damage0, **{k: jnp.stack([v] * n_starts) for k, v in nuisance.items()}}
    # Precondition with the Gauss–Newton Hessian at the near-healthy start,
    # in the free variables (the natural → free map is diagonal).
    x_ref = jax.tree_util.tree_map(lambda a: a[0], params0)
    h_nat, _, _, _, _ = gauss_newton(problem, problem.natural_from_free(x_ref))
    d = np.asarray(flatten(problem.natural_slope(x_ref)))
    c = inverse_sqrt(d[:, None] * h_nat * d[None, :])
    trace = minimise(objective, problem, params0, optimizer, precondition=(x_ref, c), progress=progress)

    best = _best_start(trace)
    free = jax.tree_util.tree_map(lambda a: a[best], trace.params)
    history, value = trace.history[:, best], float(trace.values[best])
    converged, n_iter = bool(trace.converged[best]), int(trace.iterations[best])
    stages["fit"] = (converged, n_iter, optimizer.max_iter)
    if refit:
        released = _released_elements(problem, free, threshold)
        if released is not None:
            # Relaxed fit: the sparsity prior located the zones; their sizes come from
            # the data without its shrinkage (the weight stays on elsewhere). Every start
            # goes on from its optimum: same shapes, same compiled step.
            weights = np.asarray(problem.sparsity).copy()
            weights[released] = 0.0
            problem = dataclasses.replace(problem, sparsity=jnp.asarray(weights))
            restart = trace.params
            if basis.kind == "elements":
                # Released elements at ~zero loss sit where the softplus is flat: lift them
                # to the 1 % start loss, so that the zone can widen if the data want it.
                z0 = basis.initial(0.01)
                restart = {**restart, "damage": jnp.where(jnp.asarray(released), jnp.maximum(restart["damage"], z0),
                                                          restart["damage"])}
            again = minimise(objective, problem, restart, optimizer, precondition=(x_ref, c),
                             progress=progress, desc="refit")
            best = _best_start(again)
            free = jax.tree_util.tree_map(lambda a: a[best], again.params)
            history = np.concatenate([trace.history[:, best], again.history[1:, best]])
            value, converged = float(again.values[best]), bool(again.converged[best])
            n_iter = int(trace.iterations[best] + again.iterations[best])
            stages["refit"] = (converged, int(again.iterations[best]), optimizer.max_iter)
    nat = problem.natural_from_free(free)
    factors = np.asarray(problem.factors(nat))

    post = None
    std = lower = upper = None
    noise = tuple(sigmas)
    if uncertainty:
        post = laplace(problem, nat, level=level, rescale=[not g for g in given])
        std, lower, upper = post.std, post.lower, post.upper
        noise = tuple(s * k for s, k in zip(sigmas, post.noise_scale))
        chi2 = post.chi2_per_channel  # from the linearisation's residuals: no separate simulation
    else:
        chi2 = tuple(np.mean(np.asarray(b) ** 2, axis=0) for b in problem.residual_blocks(nat))
    findings = diagnose(problem, chi2, factors, float(basis.lower), stages)
    for finding in findings:
        warnings.warn(finding, IdentificationWarning, stacklevel=2)

    vehicles_out = problem.vehicle_models(nat)
    estimates = []
    if vehicle_estimate is not None:
        eta_std = post.block_std("vehicle").reshape(len(uniq), -1) if post is not None else None
        for k, v in enumerate(vehicles_out):
            estimates.append({n: (float(getattr(v, n)),
                                  float(vehicle_estimate.prior_std * eta_std[k, j]) if eta_std is not None else None)
                              for j, n in enumerate(vehicle_estimate.names)})
        vehicles_out = tuple(jax.tree_util.tree_map(lambda a: np.asarray(a).item() if np.ndim(a) == 0 else a, v)
                             for v in vehicles_out)
    road_out, road_std = known_road, None
    if road_estimate is not None:
        road_out = vb.Profile(stations, np.asarray(road_estimate.elevation(nat["road"])))
        if post is not None:
            a = np.asarray(jax.jacfwd(road_estimate.elevation)(jnp.asarray(nat["road"])))
            road_std = np.sqrt(np.clip(np.diag(a @ post.block_covariance("road") @ a.T), 0.0, None))

    return Identification(
        stiffness_factors=factors, std=std, lower=lower, upper=upper, level=level,
        history=history, start_histories=trace.history, objective=value,
        vehicles=tuple(vehicles_out[i] for i in index), vehicle_estimates=tuple(estimates), road=road_out,
        road_std=road_std, noise=noise, chi2_per_datum=tuple(float(np.mean(c)) for c in chi2),
        chi2_per_channel=tuple(np.asarray(c) for c in chi2), warnings=tuple(findings),
        element_length=L / beam.n_elements,
        threshold=threshold, converged=converged, n_iterations=n_iter,
        elapsed=time.perf_counter() - t0, params=jax.tree_util.tree_map(np.asarray, nat), posterior=post,
        problem=problem,
    )
