"""The identification problem and its objective: ½χ² of the passes plus priors.

For pass ``i`` and recorded channel ``c`` with noise standard deviation
``σ_ic``, the weighted residual is ``ε_ic(t_k) = (a_model − a_meas)/σ_ic``
over the ``n_i`` samples that record and model both cover. In the time
domain the misfit is ``½ Σ_i Σ_c Σ_k ε²``. In the frequency domain the same
residuals are expressed in the orthonormal real DFT basis,

    ε̂_j = √(2/n)·Re E_j, √(2/n)·Im E_j (0 < j < n/2),  √(1/n)·E_j (j = 0, n/2),

with ``E = rfft(ε)``, and only the bins inside ``band`` (Hz) are kept: over
the full band this equals the time-domain misfit exactly (Parseval), and for
white noise each ε̂ is again N(0, 1), so a band-limited misfit is the exact
likelihood of the band-limited data. Limiting the band discards frequencies
where the identification model is known to be inaccurate (e.g. the
numerically damped axle-hop resonances at a coarse time step).

With ``Misfit(response="contact")`` a pass is compared through the
contact-point response of its axles instead (``vbijax.contact_point_transfer``,
``H(f)`` of the nominal vehicle): per interior DFT bin, ``z_j = H(f_j) r̂_j`` of
the orthonormal coefficients ``r̂_j`` of the unweighted DOF residual (every DOF
recorded), whitened by the Cholesky factor of its own noise covariance,

    ε̂_j = C_j⁻¹ z_j,   C_j C_jᴴ = H(f_j) diag(σ²) H(f_j)ᴴ,

its real and imaginary parts the rows. For white DOF noise ``r̂_j`` is
circular with covariance ``2 diag(σ²)``, so each row is again N(0, 1) and
independent of the others: the exact likelihood of the contact-point
response, without the periodic (Whittle) approximation, because the map acts
on the DFT coefficients themselves. The contact points move with the deck and
the road under the wheels, nearly apart from the suspension (Yang et al.
2018), which is what this response is for: ``H`` holds the masses and tyres,
not the suspension's springs and dampers. The noise of a contact point grows
as ``ω² m/k_t`` above the vehicle's axle-hop frequencies, and the whitening
weights those bins down accordingly.

The objective adds the damage ``inverse.Regularisation`` and the
whitened priors of the vehicle and road unknowns (``½‖η‖²``, ``½‖ρ‖²``).
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

import vbijax as vb

from ._discrepancy import DiscrepancyLevel, coefficient_frequencies
from ._observation import observe
from ._parametrisation import DamageBasis, Regularisation, damage_lines
from ._residual import one_sided_weights
from ._unknowns import RoadEstimate, VehicleEstimate


@dataclasses.dataclass(frozen=True)
class Misfit:
    """How records and model are compared.

    ``domain``: ``"time"`` (sample by sample) or ``"frequency"`` (orthonormal
    DFT coefficients inside ``band``). ``band``: (f_low, f_high) in Hz,
    ``None`` for everything up to the Nyquist frequency (only used in the
    frequency domain). ``response``: ``"vehicle"`` (the recorded channels
    themselves) or ``"contact"`` (the contact-point response of every axle,
    from records of every DOF of a statically determinate vehicle; frequency
    domain, interior bins: module docstring).
    """

    domain: str = "time"
    band: tuple[float, float] | None = None
    response: str = "vehicle"

    def __post_init__(self):
        if self.domain not in ("time", "frequency"):
            raise ValueError(f"misfit: domain must be 'time' or 'frequency', got {self.domain!r}")
        if self.response not in ("vehicle", "contact"):
            raise ValueError(f"misfit: response must be 'vehicle' or 'contact', got {self.response!r}")
        if self.response == "contact" and self.domain != "frequency":
            raise ValueError("misfit: response 'contact' is compared per DFT bin (its noise is coloured); "
                             "give domain='frequency'")
        if self.band is not None:
            try:
                lo, hi = (float(b) for b in self.band)
            except (TypeError, ValueError):
                raise ValueError(f"band: must be a pair (f_low, f_high) in Hz, got {self.band!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
                raise ValueError(f"band: need 0 <= f_low < f_high (Hz, finite), got {self.band!r}")
            object.__setattr__(self, "band", (lo, hi))

    def bins(self, n: int, dt: float):
        """Kept DFT bins of an ``n``-sample record: (real-part bins, imaginary-part bins, weights)."""
        f = np.fft.rfftfreq(n, dt)
        lo, hi = (0.0, math.inf) if self.band is None else self.band
        keep = (f >= lo) & (f <= hi)
        if not np.any(keep):
            raise ValueError(f"band: {self.band!r} Hz holds no DFT bin of a {n * dt:.3g} s record "
                             f"(resolution {1 / (n * dt):.3g} Hz, Nyquist {0.5 / dt:g} Hz)")
        one_sided = one_sided_weights(n)  # 1 at f = 0 and at Nyquist (no imaginary part), 2 between
        w = np.sqrt(one_sided / n)
        interior = one_sided == 2.0
        return np.flatnonzero(keep), np.flatnonzero(keep & interior), w

    def interior_bins(self, n: int, dt: float):
        """Kept DFT bins strictly between 0 and Nyquist (each with a real and an imaginary part) and their
        orthonormal weights √(2/n): ``(bins, w)``."""
        _, im, w = self.bins(n, dt)
        if im.size == 0:
            raise ValueError(f"band: {self.band!r} Hz holds no DFT bin between 0 and the Nyquist frequency "
                             f"{0.5 / dt:g} Hz of a {n * dt:.3g} s record (the contact-point response uses those)")
        return im, w[im]

    def transform(self, residual: Float[ArrayLike, "n_t n_ch"], dt: float) -> Float[Array, "m n_ch"]:
        """``residual`` (n, n_ch) in the misfit's domain: (m, n_ch)."""
        if self.domain == "time":
            return residual
        n = residual.shape[0]
        re, im, w = self.bins(n, dt)
        spec = jnp.fft.rfft(residual, axis=0)
        return jnp.concatenate([spec.real[re] * w[re, None], spec.imag[im] * w[im, None]], axis=0)


#: Real or imaginary part of a per-bin map from a pass's channels to its axles' contact points.
ContactMap = Float[ArrayLike, "_n_bins _n_axles _n_ch"]


class PassInfo(NamedTuple):
    """Static description of one pass: speed (m/s), index of its vehicle in
    ``Problem.vehicles``, recorded DOF indices, number of compared record
    samples ``n``, the model's run time (s), the record's step in model steps
    ``stride`` and the logger's filter ``taps`` on the model grid (``None``:
    point samples), see ``inverse._observation``; ``lane_offset`` (m) the
    y of the vehicle's centre line on a deck; ``coarse_taps`` the logger's
    filter on the grid ``2·dt`` of the extrapolated model's second run
    (``Problem.extrapolate``; its stride is ``stride/2``)."""

    speed: float
    vehicle: int
    channels: tuple[int, ...]
    n: int
    duration: float
    stride: int = 1
    taps: tuple[float, ...] | None = None
    lane_offset: float = 0.0
    coarse_taps: tuple[float, ...] | None = None


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["beam", "vehicles", "road", "records", "sigmas", "basis", "vehicle_nominal", "road_stations",
                 "sparsity", "discrepancy", "contact_transfer", "contact_whitening"],
    meta_fields=["passes", "groups", "misfit", "regularisation", "vehicle_estimate", "road_estimate", "dt",
                 "n_modes", "integrator", "contact", "noise_known", "extrapolate"],
)
@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything the objective needs (a pytree: arrays are leaves, the rest static).

    ``beam``: the identification model (healthy); ``vehicles``: distinct
    vehicles (nominal); ``road``: known ``vbijax.Profile`` or ``None``;
    ``records[i]`` (n_i, n_ch_i) measured accelerations, every ``passes[i].stride`` model steps;
    ``sigmas[i]`` (n_ch_i,) their noise standard deviations; ``basis``;
    ``vehicle_nominal`` (n_vehicles, n_names) nominal values of the estimated
    fields or ``None``; ``road_stations`` (n_road,) m or ``None``;
    ``sparsity`` (n_elements,) the ``l1`` weights of the regularisation per
    element (``None``: its own), a leaf so that a refit changes them without
    recompiling; ``noise_known`` per pass, whether its noise levels were
    given (not estimated from the record; empty: none given);
    ``discrepancy``: an ``inverse.DiscrepancyLevel`` (its PSDs are leaves)
    or ``None``, see ``residual_blocks``; ``contact_transfer`` per pass
    ``(Re H, Im H)`` (n_bins, n_axles, n_ch) of the nominal vehicle at the
    misfit's interior bins, its columns in the record's channel order, and
    ``contact_whitening`` its whitened map ``(Re, Im)`` of ``C⁻¹H`` at the
    pass's noise levels (``contact_whitening``), for
    ``Misfit(response="contact")`` (``None`` otherwise; change the noise
    levels with ``with_noise``, which keeps the two consistent). Static:
    ``passes`` (``PassInfo``), ``groups`` (passes simulated together,
    see ``simulate``), ``misfit``, ``regularisation``, the estimate specs,
    model ``dt`` (s), ``n_modes``, integrator and contact law, and
    ``extrapolate``: the model's response is the Richardson extrapolation of
    runs at ``dt`` and ``2·dt`` (``simulate``).
    """

    beam: vb.Beam | vb.Grillage
    vehicles: tuple[vb.Vehicle, ...]
    road: vb.Profile | vb.TwoTrackRoad | None
    records: tuple[Float[ArrayLike, "_n_t _n_ch"], ...]
    sigmas: tuple[Float[ArrayLike, " _n_ch"], ...]
    basis: DamageBasis
    vehicle_nominal: Float[ArrayLike, "n_vehicles n_names"] | None
    road_stations: Float[ArrayLike, " n_road"] | None
    passes: tuple[PassInfo, ...]
    groups: tuple[tuple[tuple[int, ...], float], ...]
    misfit: Misfit
    regularisation: Regularisation
    vehicle_estimate: VehicleEstimate | None
    road_estimate: RoadEstimate | None
    dt: float
    n_modes: int | None
    integrator: vb.Integrator
    contact: vb.ContactLaw
    sparsity: Float[ArrayLike, " n_elements"] | None = None
    noise_known: tuple[bool, ...] = ()
    discrepancy: DiscrepancyLevel | None = None
    contact_transfer: tuple[tuple[ContactMap, ContactMap], ...] | None = None
    contact_whitening: tuple[tuple[ContactMap, ContactMap], ...] | None = None
    extrapolate: bool = False

    def with_noise(self, sigmas) -> Problem:
        """This problem with the noise levels ``sigmas`` (per pass, (n_ch,)), the contact-point response's
        whitening recomputed from them."""
        sigmas = tuple(jnp.asarray(s) for s in sigmas)
        if self.contact_transfer is None:
            return dataclasses.replace(self, sigmas=sigmas)
        whitening = contact_whitening(self.contact_transfer, sigmas)
        return dataclasses.replace(self, sigmas=sigmas, contact_whitening=whitening)

    # --------------------------------------------------------- unknowns
    def natural_from_free(self, params: dict) -> dict:
        """Free optimisation variables → natural ones (damage ``z`` → weights ``u``)."""
        out = dict(params)
        out["damage"] = self.basis.weights(params["damage"])
        return out

    def free_from_natural(self, nat: dict) -> dict:
        out = dict(nat)
        out["damage"] = self.basis.free(nat["damage"])
        return out

    def natural_slope(self, params: dict) -> dict:
        """Elementwise d(natural)/d(free) (the map is diagonal)."""
        out = {k: jnp.ones_like(v) for k, v in params.items()}
        out["damage"] = self.basis.weights_slope(params["damage"])
        return out

    def factors(self, nat: dict) -> Float[Array, " n_elements"]:
        """The damage field's factors (n_elements,): the beam's elements, or a grillage's girder elements
        girder by girder (``inverse._parametrisation.damage_lines``)."""
        return self.basis.factors_from_weights(nat["damage"])

    @property
    def n_lines(self) -> int:
        """Lines of elements of the damage field: a grillage's girders, or 1."""
        return damage_lines(self.beam)

    def bridge(self, nat: dict):
        """The bridge model at ``nat``: the field's factors on its elements (a grillage's transverse
        members, which the field leaves out, at their own EI)."""
        f = self.factors(nat)
        n_members = int(np.size(self.beam.stiffness_factors))
        if n_members > f.shape[0]:
            f = jnp.concatenate([f, jnp.ones(n_members - f.shape[0], f.dtype)])
        return self.beam.with_stiffness_factors(f)

    def vehicle_models(self, nat: dict) -> tuple:
        if self.vehicle_estimate is None:
            return tuple(self.vehicles)
        return tuple(self.vehicle_estimate.apply(v, self.vehicle_nominal[i], nat["vehicle"][i])
                     for i, v in enumerate(self.vehicles))

    def road_model(self, nat: dict):
        if self.road_estimate is None:
            return self.road
        return self.road_estimate.profile(self.road_stations, nat["road"])

    # -------------------------------------------------------- simulation
    def simulate(self, nat: dict) -> tuple[Float[Array, "_n_t _n_ch"], ...]:
        """Model accelerations per pass on the compared window: tuple of (n_i, n_ch_i).

        Passes whose vehicles share a pytree structure form a group run as
        one ``vmap`` over speed (and vehicle, when they differ) for the
        group's longest crossing: one scan instead of one per pass, several
        times faster to run and to compile. Samples after a pass's own
        crossing are simply not compared.

        With ``extrapolate`` each group also runs at ``2·dt`` and the response
        is ``(4·â(dt) − â(2dt))/3`` of the two logged records: Richardson's
        extrapolation, which cancels the leading ``dt²`` term of a second-order
        integrator's error (HHT-α, Newmark's average acceleration), at 1.5× the
        cost of the run at ``dt`` (Richardson 1911; Hairer, Nørsett & Wanner,
        *Solving ODEs I*, §II.9).
        """
        beam = self.bridge(nat)
        vehicles = self.vehicle_models(nat)
        road = self.road_model(nat)
        out = [None] * len(self.passes)
        for members, duration in self.groups:
            which = [self.passes[i].vehicle for i in members]
            speeds = jnp.asarray([self.passes[i].speed for i in members])
            lanes = [self.passes[i].lane_offset for i in members]
            if len(set(which)) == 1:
                veh, axis = vehicles[which[0]], None
            else:
                veh, axis = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[vehicles[k] for k in which]), 0
            # One lane for the group enters as a constant (every beam's case); several are mapped.
            lane, lane_axis = (lanes[0], None) if len(set(lanes)) == 1 else (jnp.asarray(lanes), 0)

            def run(speed, vehicle, lane, dt):
                return vb.simulate(beam, vehicle, speed=speed, dt=dt, road=road, integrator=self.integrator,
                                   contact=self.contact, duration=duration, n_modes=self.n_modes,
                                   lane_offset=lane).vehicle_acceleration

            acc = jax.vmap(partial(run, dt=self.dt), in_axes=(0, axis, lane_axis))(speeds, veh, lane)
            coarse = None
            if self.extrapolate:
                coarse = jax.vmap(partial(run, dt=2.0 * self.dt), in_axes=(0, axis, lane_axis))(speeds, veh, lane)
            for j, i in enumerate(members):
                info = self.passes[i]
                cols = np.asarray(info.channels)
                out[i] = observe(acc[j][:, cols], info.taps, info.stride, info.n)
                if coarse is not None:
                    half = observe(coarse[j][:, cols], info.coarse_taps, info.stride // 2, info.n)
                    out[i] = (4.0 * out[i] - half) / 3.0
        return tuple(out)

    def misfit_rows(self, info: PassInfo) -> int:
        """Rows per channel of a pass's residual block: its samples, or its spectral coefficients."""
        if self.misfit.response == "contact":
            return 2 * self.misfit.interior_bins(info.n, self.dt * info.stride)[0].size
        return self.misfit.transform(np.zeros((info.n, len(info.channels))), self.dt * info.stride).shape[0]

    def n_columns(self, info: PassInfo) -> int:
        """Columns of a pass's residual block: its recorded channels, or its axles' contact points."""
        return len(self.channel_names(info))

    def channel_names(self, info: PassInfo) -> list[str]:
        """The names of a pass's residual columns: the recorded DOFs, or ``contact_<axle DOF>`` per axle for
        the contact-point response (the DOF each tyre bears on)."""
        names = self.vehicles[info.vehicle].dof_names
        if self.misfit.response == "contact":
            tyres = np.asarray(self.vehicles[info.vehicle].as_linear().contact_matrix, float)
            return [f"contact_{names[int(np.argmax(np.abs(row)))]}" for row in tyres]
        return [names[c] for c in info.channels]

    def contact_block(self, residual: Float[Array, "n n_ch"], info: PassInfo, whitening) -> Float[Array, "m n_axles"]:
        """A pass's contact-point residual whitened by its own noise (module docstring): (2·n_bins, n_axles).

        ``residual`` (n, n_ch) the unweighted DOF residual; ``whitening`` the
        pass's ``(Re, Im)`` of ``C⁻¹H`` (``contact_whitening``).
        """
        bins, w = self.misfit.interior_bins(info.n, self.dt * info.stride)
        spec = jnp.fft.rfft(residual, axis=0)[bins] * jnp.asarray(w)[:, None]
        white = jnp.einsum("bac,bc->ba", jnp.asarray(whitening[0]) + 1j * jnp.asarray(whitening[1]), spec)
        return jnp.concatenate([white.real, white.imag], axis=0)

    def residual_blocks(self, nat: dict) -> tuple[Float[Array, "_m _n_ch"], ...]:
        """Weighted residuals per pass in the misfit's domain: tuple of (m_i, n_ch_i).

        With a ``discrepancy`` the residuals are taken to the orthonormal DFT
        basis (over the misfit's band; all of it for a time-domain misfit, the
        same χ² by Parseval) and each coefficient is whitened by
        ``√(σ² + D(f)·f_s/2)`` instead of ``σ`` (``inverse._discrepancy``).
        """
        out = []
        for i, (model, rec, sig, info) in enumerate(zip(self.simulate(nat), self.records, self.sigmas, self.passes)):
            dt = self.dt * info.stride
            if self.misfit.response == "contact":
                out.append(self.contact_block(model - rec, info, self.contact_whitening[i]))
                continue
            if self.discrepancy is None:
                out.append(self.misfit.transform((model - rec) / sig, dt))
                continue
            spectral = Misfit("frequency", self.misfit.band)
            f = coefficient_frequencies(spectral, info.n, dt)
            var = jnp.stack([self.discrepancy.variance(name, f, 1.0 / dt) for name in self.channel_names(info)],
                            axis=1)
            sig = jnp.asarray(sig)
            out.append(spectral.transform((model - rec) / sig, dt) * jax.lax.rsqrt(1.0 + var / sig**2))
        return tuple(out)

    def penalty(self, nat: dict) -> Float[Array, ""]:
        """Regularisation and priors (scalar), in units of ½χ²."""
        lines = (self.n_lines, -1)
        sparsity = None if self.sparsity is None else jnp.reshape(self.sparsity, lines)
        out = self.regularisation.penalty(jnp.reshape(self.factors(nat), lines), sparsity)
        for key in ("vehicle", "road"):
            if key in nat:
                out = out + 0.5 * jnp.sum(nat[key] ** 2)
        return out


def contact_whitening(transfer, sigmas) -> tuple:
    """Per pass ``(Re, Im)`` of ``C⁻¹H`` (n_bins, n_axles, n_ch), ``C Cᴴ = H diag(σ²) Hᴴ`` per bin (module
    docstring), from each pass's ``(Re H, Im H)`` and noise levels σ (n_ch,). Computed once, in NumPy: it is
    constant through a fit."""
    out = []
    for (re, im), sig in zip(transfer, sigmas):
        h = np.asarray(re) + 1j * np.asarray(im)
        cov = np.einsum("bac,c,bdc->bad", h, np.asarray(sig, float) ** 2, h.conj())
        white = np.linalg.solve(np.linalg.cholesky(cov), h)
        out.append((white.real.copy(), white.imag.copy()))
    return tuple(out)


def pass_groups(passes, vehicles) -> tuple:
    """Group passes by vehicle pytree structure: ((pass indices), duration s) per group."""
    groups: dict = {}
    for i, info in enumerate(passes):
        key = jax.tree_util.tree_structure(vehicles[info.vehicle])
        groups.setdefault(key, []).append(i)
    return tuple((tuple(m), max(passes[i].duration for i in m)) for m in groups.values())


def objective_natural(problem: Problem, nat: dict) -> Float[Array, ""]:
    """½χ² + penalty at natural unknowns ``nat``."""
    chi2 = sum(jnp.sum(b**2) for b in problem.residual_blocks(nat))
    return 0.5 * chi2 + problem.penalty(nat)


def objective(problem: Problem, params: dict) -> Float[Array, ""]:
    """The objective at the free optimisation variables ``params`` (what the optimiser minimises)."""
    return objective_natural(problem, problem.natural_from_free(params))
