"""Stage 1 of an identification: the ``Problem`` built from the measured passes.

``build_problem`` checks every input eagerly, chooses the model step, puts
each record on the model's time grid (``inverse._observation``), weights
each channel by its noise level and assembles the unknowns (damage basis,
vehicle and road estimates) and their priors into one ``inverse.Problem``.
``ModelSettings`` holds the numerics of the identification model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

import vbijax as vb

from ._loss import Misfit, PassInfo, Problem, contact_whitening, pass_groups
from ._measurement import Measurement
from ._observation import default_model_step, logger_taps
from ._parametrisation import DamageBasis, Regularisation, damage_lines
from ._unknowns import RoadEstimate, VehicleEstimate

#: Default damage prior: each element's loss ~ N(0, 0.2²) (a 30 % loss is 1.5 σ of one element; the
#: data of a zone's several elements outweigh it), plus a total-variation term that favours
#: piecewise-constant fields (a zone is a run of equal losses), plus a sparsity weight of 50 per
#: unit loss (an exponential prior, mean loss 2 %). With the road unknown, a 30 % loss over 2.5 m and
#: a 9 % loss over the whole span fit the 0–8 Hz data of the verification benchmark about equally
#: well, and without the sparsity term the L2 and TV terms prefer the uniform softening; with it the
#: loss gathers at the zone, and ``inverse.refit_zones`` then lifts the weight there. With one
#: unknown per element the verification half-car's three noisy passes fit to χ²/datum ≈ 1.05–1.12,
#: where ten quadratic B-splines cannot represent a 2.5 m zone.
DEFAULT_REGULARISATION = Regularisation(l2=25.0, tv=20.0, l1=50.0)


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Numerics of the identification model.

    ``dt`` (s): the model's integration step, apart from the records' steps.
    A record sampled every ``k`` model steps (``k`` whole) is compared at
    its own sample times with the model's response filtered as its logger
    filtered it (``Measurement.cutoff``); a record finer than ``dt`` is
    resampled to it. ``None`` (default): the largest step that divides every
    record's step and keeps the phase drift of the vehicle's highest mode
    over the crossing within ``inverse._observation.PHASE_DRIFT`` rad.
    ``n_modes``: bridge modes kept; ``"auto"`` (default) the rule of
    ``vbijax.simulate`` (``vbijax.auto_n_modes`` at the model step), with
    the static correction for the modes left out; ``None`` keeps all modes.
    ``integrator`` (default ``vbijax.HHT()``) and ``contact`` (default
    ``vbijax.LinearContact()``) as in ``vbijax.simulate``. ``extrapolate``:
    the model's response is the Richardson extrapolation of runs at ``dt``
    and ``2·dt`` (``inverse.Problem.simulate``), which cancels the
    integrator's ``dt²`` error term at 1.5× the cost; every record's step
    must then be a whole multiple of ``2·dt``, and the default ``dt`` is
    chosen so. Off by default: on the campaign benchmark it made the model
    more accurate but the identification's intervals less calibrated (the
    identification page).
    """

    dt: float | None = None
    n_modes: int | str | None = "auto"
    integrator: vb.HHT | vb.Newmark = dataclasses.field(default_factory=vb.HHT)
    contact: vb.LinearContact | vb.SmoothContact = dataclasses.field(default_factory=vb.LinearContact)
    extrapolate: bool = False

    def __post_init__(self):
        if self.dt is not None:
            dt = float(self.dt)
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(f"model.dt: must be a finite number > 0 (s) or None, got {self.dt!r}")
            object.__setattr__(self, "dt", dt)
        if self.n_modes is not None and self.n_modes != "auto":
            vb.check_int("model.n_modes", self.n_modes, 1)
        if not isinstance(self.integrator, (vb.HHT, vb.Newmark)):
            raise ValueError(f"model.integrator: must be a vb.HHT or vb.Newmark, got {type(self.integrator).__name__}")
        if not isinstance(self.extrapolate, bool):
            raise ValueError(f"model.extrapolate: must be True or False, got {self.extrapolate!r}")
        if not isinstance(self.contact, (vb.LinearContact, vb.SmoothContact)):
            raise ValueError(f"model.contact: must be a vb.LinearContact or vb.SmoothContact, "
                             f"got {type(self.contact).__name__}")

    def modes(self, beam: vb.Beam, dt: float) -> int | None:
        """The number of bridge modes for ``beam`` at the model step ``dt`` (s) (``None``: all),
        checked against its free DOFs as ``vbijax.simulate`` checks it (``vbijax.resolve_n_modes``)."""
        return vb.resolve_n_modes(self.n_modes, beam, dt, field="model.n_modes")

    def step(self, measurements, vehicles, length: float) -> float:
        """The model step (s): ``dt``, or the accuracy rule over these passes."""
        if self.dt is not None:
            return self.dt
        highest = max(float(np.max(np.asarray(v.natural_frequencies()))) for v in vehicles)
        duration = max(crossing_time(length, v, m.speed) for m, v in zip(measurements, vehicles))
        return default_model_step([m.dt for m in measurements], highest, duration, self.integrator,
                                  pair=self.extrapolate)


def crossing_time(beam_length: float, vehicle, speed: float) -> float:
    """Time (s) from the first axle at the left support to the last axle leaving the span."""
    return vb.MovingVehicle(vehicle, float(speed)).exit_time(beam_length)


def _on_model_grid(m: Measurement, dt: float, where: str, extrapolate: bool = False):
    """``(record, stride, taps, coarse_taps)``: how pass ``m`` is compared with a model stepped at ``dt`` (s).

    A record sampled every ``stride`` model steps (a whole number) is kept
    as it is and the model's response filtered and sampled like it
    (``inverse._observation``); a record finer than the model step is
    resampled to it (anti-aliased) and compared step by step. With
    ``extrapolate`` the stride must be even (the second run, at ``2·dt``,
    samples the record too) and ``coarse_taps`` is the filter on its grid.
    """
    ratio = m.dt / dt
    if ratio < 1.0 - 1e-9:
        if extrapolate:
            raise _unpaired(m, dt, where)
        try:
            return m.resample(dt), 1, None, None
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
    stride = round(ratio)
    if abs(ratio - stride) > 1e-6 * ratio:
        finer = m.dt / math.ceil(ratio)
        raise ValueError(f"{where}.dt: the record's step {m.dt:g} s is not a whole multiple of the model step "
                         f"dt = {dt:g} s; give a model dt that divides it (e.g. {finer:g} s) or one >= {m.dt:g} s")
    if extrapolate and stride % 2:
        raise _unpaired(m, dt, where)
    taps = _taps(m.cutoff, stride, dt)
    return m, stride, taps, _taps(m.cutoff, stride // 2, 2.0 * dt) if extrapolate else None


def _unpaired(m: Measurement, dt: float, where: str) -> ValueError:
    """The refusal of a record whose step is no whole multiple of ``2·dt`` under ``model.extrapolate``."""
    return ValueError(f"{where}.dt: the record's step {m.dt:g} s is not a whole multiple of 2·dt = {2 * dt:g} s, "
                      f"which model.extrapolate needs (its second run is at 2·dt); give a model dt that divides "
                      f"{m.dt / 2:g} s, model.dt=None to have one chosen, or model.extrapolate=False")


def _taps(cutoff, stride: int, dt: float):
    """The logger's filter on a model grid ``dt`` (s) sampled every ``stride`` steps: ``None`` where the record
    holds the grid's own samples unfiltered (no cutoff below the grid's Nyquist frequency)."""
    at_nyquist = cutoff is None or cutoff >= 0.5 / dt * (1.0 - 1e-9)
    return None if stride == 1 and at_nyquist else logger_taps(cutoff, dt)


def measurement_list(measurements) -> list:
    """``measurements`` (one ``inverse.Measurement`` or a non-empty sequence of them) as a list, else a
    ``ValueError`` naming the field."""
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
    return measurements


def _vehicles_per_pass(vehicle, n: int) -> list:
    if isinstance(vehicle, Sequence) and not isinstance(vehicle, str):
        items = list(vehicle)
        if len(items) != n:
            raise ValueError(f"vehicle: give one vehicle for all passes or one per measurement ({n}), "
                             f"got {len(items)}")
    else:
        items = [vehicle] * n
    for i, v in enumerate(items):
        if isinstance(v, vb.MovingVehicle):
            raise ValueError(f"vehicle[{i}]: give the vehicle itself; the speed comes from the measurement")
        if not isinstance(v, vb.Vehicle):
            raise ValueError(f"vehicle[{i}]: must be a vbijax vehicle (e.g. vb.HalfCar), got {type(v).__name__}")
        if not tuple(v.dof_names):
            raise ValueError(f"vehicle[{i}]: {type(v).__name__} has no degrees of freedom to measure")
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


def _passes(measurements, items, index, dt: float, length: float, misfit: Misfit, beam, extrapolate: bool):
    """Per pass: its ``PassInfo``, the compared record (n, n_ch), its noise levels and whether they were given."""
    passes, records, sigmas, known = [], [], [], []
    for i, (m, v) in enumerate(zip(measurements, items)):
        where = f"measurements[{i}]"
        cols = m.channel_indices(v.dof_names, where=where)
        try:
            vb.check_lane(beam, v, m.lane_offset)
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
        crossing = crossing_time(length, v, m.speed)
        rec, stride, taps, coarse_taps = _on_model_grid(m, dt, where, extrapolate)
        rec.check_covers(crossing, where=where)
        steps = vb.step_count(crossing, dt)
        n = min(rec.n_samples, steps // stride + 1)
        info = PassInfo(m.speed, index[i], cols, n, steps * dt, stride, taps, m.lane_offset, coarse_taps)
        if misfit.domain == "frequency":
            misfit.bins(info.n, dt * info.stride)  # raises if the band holds no bin
        passes.append(info)
        records.append(np.asarray(rec.vehicle_acceleration[:n]))
        sigmas.append(np.asarray(rec.noise_level(), float))
        known.append(bool(rec.noise_known))
    return passes, records, sigmas, known


def _contact_transfer(passes, vehicles, dt: float, misfit: Misfit):
    """Per pass ``(Re H, Im H)`` (n_bins, n_axles, n_ch) of its vehicle's contact-point transfer function at
    the misfit's interior bins, columns in the record's order (``Misfit(response="contact")``); each pass
    must record every DOF."""
    out = []
    for i, info in enumerate(passes):
        vehicle = vehicles[info.vehicle]
        names = tuple(vehicle.dof_names)
        if sorted(info.channels) != list(range(len(names))):
            raise ValueError(f"measurements[{i}].channels: the contact-point response needs a record of every DOF "
                             f"of the {type(vehicle).__name__} {names}; got {tuple(names[c] for c in info.channels)}")
        bins, _ = misfit.interior_bins(info.n, dt * info.stride)
        f = np.fft.rfftfreq(info.n, dt * info.stride)[bins]
        h = np.asarray(vb.contact_point_transfer(vehicle, f))[:, :, np.asarray(info.channels)]
        out.append((h.real.copy(), h.imag.copy()))
    return tuple(out)


def _damage_basis(basis, beam) -> DamageBasis:
    if basis is None:
        return DamageBasis.elements(beam)
    if not isinstance(basis, DamageBasis):
        raise ValueError(f"basis: must be an inverse.DamageBasis, got {type(basis).__name__}")
    n = damage_lines(beam) * beam.n_elements
    if basis.n_elements != n:
        what = "the beam has" if isinstance(beam, vb.Beam) else "the grillage's girders have"
        raise ValueError(f"basis: built for {basis.n_elements} elements, {what} {n}")
    return basis


def _road(road, measurements, items, length: float, max_offset: float, deck: bool):
    """``(known profile, estimate, stations)`` of the ``road`` argument, checked to cover every crossing."""
    if isinstance(road, RoadEstimate) and deck:
        raise ValueError("road: an inverse.RoadEstimate (one unknown profile) is not defined on a deck yet, whose "
                         "wheels ride two tracks; give the road (a vb.Profile or vb.TwoTrackRoad)")
    if isinstance(road, RoadEstimate):
        stations = road.stations(length, max_offset)
        if stations[0] > -max_offset + 1e-9 or stations[-1] < length + max_offset - 1e-9:
            raise ValueError(f"road: RoadEstimate stations [{stations[0]:g}, {stations[-1]:g}] m do not cover the "
                             f"crossing [{-max_offset:g}, {length + max_offset:g}] m")
        return None, road, stations
    if isinstance(road, (vb.Profile, vb.TwoTrackRoad)):
        # Over each pass's compared crossing (the model itself runs a group's longest one).
        for m, v in zip(measurements, items):
            vb.check_road_covers(road, [vb.MovingVehicle(v, m.speed)], crossing_time(length, v, m.speed))
        return road, None, None
    if road is not None:
        raise ValueError(f"road: must be None (smooth), a vb.Profile, a vb.TwoTrackRoad or an inverse.RoadEstimate, "
                         f"got {type(road).__name__}")
    return None, None, None


def _vehicle_estimate(estimate) -> VehicleEstimate | None:
    if estimate is None or isinstance(estimate, VehicleEstimate):
        return estimate
    raise ValueError(f"vehicle_estimate: must be an inverse.VehicleEstimate (e.g. VehicleEstimate(('ks', 'cs'))), "
                     f"got {type(estimate).__name__}")


def checked(name: str, value, kind, default):
    """``value`` (``default`` when ``None``) checked to be a ``kind``, named ``name`` in the error."""
    if value is None:
        return default
    if not isinstance(value, kind):
        raise ValueError(f"{name}: must be an inverse.{kind.__name__}, got {type(value).__name__}")
    return value


def build_problem(
    beam: vb.Beam | vb.Grillage,
    vehicle,
    measurements,
    road=None,
    *,
    basis: DamageBasis | None = None,
    regularisation: Regularisation | None = None,
    vehicle_estimate: VehicleEstimate | None = None,
    model: ModelSettings | None = None,
    misfit: Misfit | None = None,
) -> Problem:
    """The identification ``Problem`` of ``measurements`` on the healthy model ``beam``: a
    ``vbijax.Beam``, or a ``vbijax.Grillage`` whose girder elements carry the damage field (each
    measurement's ``lane_offset`` places its pass across the deck).

    ``vehicle``: the vehicle of every pass, or a sequence with one per
    measurement (passes given the same object share estimated parameters).
    ``measurements``: ``inverse.Measurement`` s, one per pass. ``road``:
    ``None`` (smooth), a known ``vbijax.Profile``, or an
    ``inverse.RoadEstimate`` to estimate jointly. ``basis``: the damage
    parametrisation and its bounds (default ``DamageBasis.elements(beam)``,
    factors in (0.05, 1]); ``regularisation`` (default
    ``DEFAULT_REGULARISATION``); ``vehicle_estimate``: an
    ``inverse.VehicleEstimate`` or ``None``; ``model``: ``ModelSettings``;
    ``misfit``: ``inverse.Misfit`` (default: time domain; with
    ``response="contact"`` every pass records every DOF, and the contact
    points' transfer function is that of the nominal vehicle, also under a
    ``vehicle_estimate``). Every input is
    checked here, before anything is traced.
    """
    vb.require_x64("identify")
    n_lines = damage_lines(beam)  # refuses anything but a beam or a grillage
    if not np.allclose(np.asarray(beam.stiffness_factors), 1.0):
        raise ValueError("beam: the identification model must be the healthy bridge (stiffness_factors all 1); "
                         "the damage is what identify estimates")
    model = checked("model", model, ModelSettings, ModelSettings())
    misfit = checked("misfit", misfit, Misfit, Misfit())
    regularisation = checked("regularisation", regularisation, Regularisation, DEFAULT_REGULARISATION)
    basis = _damage_basis(basis, beam)
    vehicle_estimate = _vehicle_estimate(vehicle_estimate)
    measurements = measurement_list(measurements)
    items = _vehicles_per_pass(vehicle, len(measurements))
    uniq, index = _distinct(items)
    length = float(beam.length)
    dt = model.step(measurements, items, length)
    n_modes = model.modes(beam, dt)
    passes, records, sigmas, known = _passes(measurements, items, index, dt, length, misfit, beam, model.extrapolate)
    max_offset = max(float(np.max(np.asarray(v.offsets(), float))) for v in uniq)
    known_road, road_estimate, stations = _road(road, measurements, items, length, max_offset,
                                                not isinstance(beam, vb.Beam))
    nominal = None if vehicle_estimate is None else np.stack([vehicle_estimate.nominal(v) for v in uniq])
    transfer = _contact_transfer(passes, uniq, dt, misfit) if misfit.response == "contact" else None
    return Problem(
        beam=beam, vehicles=tuple(uniq), road=known_road, records=tuple(records), sigmas=tuple(sigmas),
        basis=basis, vehicle_nominal=nominal, road_stations=stations, passes=tuple(passes),
        groups=pass_groups(passes, uniq), misfit=misfit, regularisation=regularisation,
        vehicle_estimate=vehicle_estimate, road_estimate=road_estimate, dt=dt, n_modes=n_modes,
        integrator=model.integrator, contact=model.contact, extrapolate=model.extrapolate,
        sparsity=jnp.asarray(regularisation.sparsity(n_lines * beam.n_elements)), noise_known=tuple(known),
        contact_transfer=transfer, contact_whitening=None if transfer is None else contact_whitening(transfer, sigmas),
    )
