"""Measured vehicle accelerations of one crossing, their loaders and resampling.

A ``Measurement`` is one pass of a vehicle over the bridge: the absolute
accelerations of some of its degrees of freedom (m/s², rad/s² for pitch),
sampled every ``dt`` seconds from ``t = 0``, the instant the first axle is at
the left support, at constant ``speed`` (m/s). This is the convention of
``vbijax.simulate`` with ``approach_length = 0``, so record sample ``k``
and model sample ``k`` are the same instant.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from functools import partial
from pathlib import Path

import jax
import numpy as np
from jaxtyping import ArrayLike, Float, Int

#: Smallest share of the crossing a record must cover (the issue's 90 % rule).
MIN_COVERAGE = 0.9


@partial(jax.tree_util.register_dataclass, data_fields=["vehicle_acceleration", "noise"],
         meta_fields=["speed", "dt", "channels", "noise_is_estimate", "cutoff", "lane_offset"])
@dataclasses.dataclass(frozen=True)
class Measurement:
    """One crossing: accelerations ``(n_t, n_channels)`` sampled every ``dt`` s from t = 0.

    ``speed`` (m/s, > 0, constant over the crossing); ``dt`` (s, > 0);
    ``vehicle_acceleration`` (n_t, n_channels), m/s² (rad/s² for rotations),
    absolute and without gravity, sample ``k`` at ``t = k·dt`` with t = 0 when
    the first axle is at the left support. ``channels``: names of the
    columns, a subset of the vehicle's ``dof_names`` (e.g. ``("bounce",
    "pitch")``); ``None`` means all DOFs in the vehicle's order. ``noise``:
    optional standard deviation of the measurement noise per channel
    (n_channels,), same units; when absent it is estimated (see
    ``noise_level``). ``noise_is_estimate``: ``noise`` holds an estimate
    (as ``resample`` stores it, from the record before resampling)
    rather than a known level, so identification may revise it from the
    residuals. ``cutoff``: the cut-off frequency (Hz, at most the Nyquist
    frequency ``1/(2 dt)``) of the logger's anti-alias filter, taken as a
    zero-phase low-pass (``inverse._observation``); ``None``: the record
    holds point samples of the response. Identification filters the model's
    response the same way before comparing. ``lane_offset`` (m): on a 3D
    deck, the y of the vehicle's centre line in this pass (0 on a beam).
    """

    speed: float
    dt: float
    vehicle_acceleration: Float[ArrayLike, "n_t n_ch"]
    channels: tuple[str, ...] | None = None
    noise: Float[ArrayLike, " n_ch"] | Float[ArrayLike, ""] | None = None
    noise_is_estimate: bool = False
    cutoff: float | None = None
    lane_offset: float = 0.0

    def __post_init__(self):
        acc = self.vehicle_acceleration
        if acc is None or isinstance(acc, jax.core.Tracer) or isinstance(self.noise, jax.core.Tracer):
            return  # JAX rebuilding the pytree with placeholders or tracers: nothing to check
        speed, dt = _positive("speed", self.speed), _positive("dt", self.dt)
        a = np.asarray(acc, dtype=float)
        if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 1:
            raise ValueError(
                f"vehicle_acceleration: must be a 2-D array (n_t >= 2, n_channels >= 1), got shape {a.shape}")
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            row, col = bad[0]
            raise ValueError(
                f"vehicle_acceleration: holds {bad.shape[0]} non-finite value(s) (NaN or inf); the first at "
                f"sample {row} (t = {row * dt:g} s), channel {col}; remove or fill them before identification")
        channels = self.channels
        if channels is not None:
            if isinstance(channels, str) or not all(isinstance(c, str) for c in channels):
                raise ValueError(f"channels: must be a sequence of DOF names (str), got {channels!r}")
            channels = tuple(channels)
            if len(set(channels)) != len(channels):
                raise ValueError(f"channels: names must be unique, got {channels!r}")
            if len(channels) != a.shape[1]:
                raise ValueError(
                    f"channels: {len(channels)} name(s) {channels!r} for {a.shape[1]} column(s) of "
                    "vehicle_acceleration")
        noise = self.noise
        if noise is not None:
            noise = np.asarray(noise, dtype=float)
            if noise.ndim == 0:
                noise = np.full(a.shape[1], float(noise))
            if noise.shape != (a.shape[1],) or not np.all(np.isfinite(noise)) or not np.all(noise > 0):
                raise ValueError(
                    f"noise: must be finite and > 0 with one entry per channel ({a.shape[1]}), got {noise!r}")
        if self.cutoff is not None:
            cutoff = _positive("cutoff", self.cutoff)
            if cutoff > 0.5 / dt * (1.0 + 1e-9):
                raise ValueError(f"cutoff: must be at most the record's Nyquist frequency {0.5 / dt:g} Hz "
                                 f"(dt = {dt:g} s), got {cutoff:g} Hz")
            object.__setattr__(self, "cutoff", cutoff)
        lane = float(self.lane_offset) if isinstance(self.lane_offset, (int, float, np.number)) else math.nan
        if not math.isfinite(lane):
            raise ValueError(f"lane_offset: must be a finite number (m), got {self.lane_offset!r}")
        object.__setattr__(self, "lane_offset", lane)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "vehicle_acceleration", a)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "noise", noise)
        object.__setattr__(self, "noise_is_estimate", bool(self.noise_is_estimate) and noise is not None)

    # ------------------------------------------------------------- geometry
    @property
    def n_samples(self) -> int:
        return int(np.shape(self.vehicle_acceleration)[0])

    @property
    def n_channels(self) -> int:
        return int(np.shape(self.vehicle_acceleration)[1])

    @property
    def noise_known(self) -> bool:
        """True when ``noise`` is a known level (given, not estimated)."""
        return self.noise is not None and not self.noise_is_estimate

    @property
    def duration(self) -> float:
        """Time covered by the record, ``(n_t − 1)·dt`` (s)."""
        return (self.n_samples - 1) * self.dt

    @property
    def t(self) -> Float[np.ndarray, " n_t"]:
        """(n_t,) sample times, s."""
        return self.dt * np.arange(self.n_samples)

    def channel_indices(self, dof_names, where: str = "measurement") -> tuple:
        """Columns of the vehicle's acceleration that this record holds, checked against ``dof_names``."""
        dof_names = tuple(dof_names)
        if self.channels is None:
            if self.n_channels != len(dof_names):
                raise ValueError(
                    f"{where}.vehicle_acceleration: has {self.n_channels} channel(s) but the vehicle has "
                    f"{len(dof_names)} DOFs {dof_names}; name the recorded ones with channels=")
            return tuple(range(len(dof_names)))
        unknown = [c for c in self.channels if c not in dof_names]
        if unknown:
            raise ValueError(f"{where}.channels: {unknown!r} not among the vehicle's DOFs; allowed: {dof_names}")
        return tuple(dof_names.index(c) for c in self.channels)

    def check_covers(self, crossing: float, where: str = "measurement") -> None:
        """Refuse a record that covers less than 90 % of the crossing time ``crossing`` (s)."""
        if self.duration < MIN_COVERAGE * crossing - 1e-9:
            raise ValueError(
                f"{where}.vehicle_acceleration: the record covers {self.duration:.4g} s = "
                f"{100 * self.duration / crossing:.1f} % of the crossing ({crossing:.4g} s at {self.speed:g} m/s); "
                f"at least {100 * MIN_COVERAGE:.0f} % is needed (measurement shorter than the crossing)")

    # --------------------------------------------------------------- noise
    def noise_level(self) -> Float[np.ndarray, " n_ch"]:
        """Noise standard deviation per channel (n_channels,): ``noise`` if given, else estimated.

        The estimate is the robust spread of the record's top frequency bands
        below its logger's cutoff (``estimate_noise``), where the vehicle's own
        response is smallest.
        """
        if self.noise is not None:
            return np.asarray(self.noise, float)
        return estimate_noise(self.vehicle_acceleration, self.dt, self.cutoff)

    # ---------------------------------------------------------- resampling
    def resample(self, dt: float) -> "Measurement":
        """The record on the grid ``t = k·dt`` (anti-aliased; coarser grids only).

        Low-pass filtered at the new Nyquist frequency ``1/(2 dt)`` with a
        Blackman-windowed sinc (zero phase: no time shift), then linearly
        interpolated at the new sample times. A given ``noise`` is scaled by
        the filter's white-noise gain ``√Σh²`` (≈ √(dt_old/dt)); without one,
        the noise is estimated here, on the white noise of the original
        samples, scaled the same way and stored with ``noise_is_estimate``
        (the filtered record's noise is no longer white up to its Nyquist
        frequency). A finer ``dt`` than the record's is refused: it would
        invent content above the record's Nyquist frequency.
        """
        dt = _positive("dt", dt)
        if math.isclose(dt, self.dt, rel_tol=1e-9):
            return self
        acc, gain = resample(self.vehicle_acceleration, self.dt, dt)
        noise = self.noise_level() * gain
        # The filter at the new Nyquist frequency is the new record's anti-alias filter.
        cutoff = 0.5 / dt if self.cutoff is None else min(self.cutoff, 0.5 / dt)
        return Measurement(self.speed, dt, acc, self.channels, noise, not self.noise_known, cutoff, self.lane_offset)

    # ------------------------------------------------------------------ io
    def save_npz(self, path) -> None:
        """Write ``time``, ``vehicle_acceleration``, ``speed``, ``dt``, ``channels`` (and ``noise``, ``cutoff``,
        ``lane_offset``)."""
        extra = {} if self.noise is None else {"noise": np.asarray(self.noise)}
        if self.channels is not None:
            extra["channels"] = np.asarray(self.channels)
        if self.noise_is_estimate:
            extra["noise_is_estimate"] = np.asarray(True)
        if self.cutoff is not None:
            extra["cutoff"] = np.asarray(self.cutoff)
        if self.lane_offset != 0.0:
            extra["lane_offset"] = np.asarray(self.lane_offset)
        np.savez(path, time=self.t, vehicle_acceleration=np.asarray(self.vehicle_acceleration),
                 speed=self.speed, dt=self.dt, **extra)

    def save_csv(self, path, time_column: str = "time") -> None:
        """Write a header ``time,<channel>,...`` and one row per sample."""
        names = self.channels if self.channels is not None else tuple(f"dof{i}" for i in range(self.n_channels))
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow((time_column,) + tuple(names))
            for t, row in zip(self.t, np.asarray(self.vehicle_acceleration)):
                w.writerow([repr(float(t))] + [repr(float(x)) for x in row])


def _positive(name, value) -> float:
    if isinstance(value, jax.core.Tracer):
        raise ValueError(f"{name}: must be a concrete number, not a JAX tracer")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return x


#: Bands of the noise estimate: the upper three quarters of the white part of the record's band.
NOISE_BANDS = 3
#: Fraction of a logger's cutoff up to which its anti-alias filter is taken as flat.
FILTER_FLAT = 0.8
#: Median of |x| for a standard normal x.
_MAD_NORMAL = 0.6744897501960817


def noise_band_edges(n: int, dt: float | None = None, cutoff: float | None = None) -> Int[np.ndarray, " n_bands+1"]:
    """The DFT bin indices that bound the ``NOISE_BANDS`` bands of a record of ``n`` samples (``noise_band_levels``):
    the upper three quarters of its white band, to the Nyquist bin for point samples, to ``FILTER_FLAT``
    of the logger's ``cutoff`` (Hz; ``dt`` s needed with it). Refuses records too short for them."""
    if n < 64:
        raise ValueError(f"vehicle_acceleration: need >= 64 samples to estimate the noise, got {n}")
    top = n // 2
    if cutoff is not None:
        if dt is None:
            raise ValueError("dt: needed with cutoff (the record's step, s)")
        top = min(top, int(FILTER_FLAT * float(cutoff) * float(dt) * n))
    edges = np.linspace(top / 4, top, NOISE_BANDS + 1).astype(int)
    if edges[1] - edges[0] < 8:
        raise ValueError(f"vehicle_acceleration: {n} samples leave too few frequency bins below the filter's "
                         "cutoff to estimate the noise")
    return edges


def noise_band_levels(acc: Float[ArrayLike, "n_t n_ch"], dt: float | None = None, cutoff: float | None = None
                      ) -> tuple[Float[np.ndarray, "n_bands n_ch"], Float[np.ndarray, " n_bands+1"]]:
    """The white-noise level each of ``NOISE_BANDS`` bands of the record's white band implies, per column.

    Returns ``(levels, edges)``: ``levels`` (n_bands, n_ch) each band's
    ``σ_band/√w`` (``estimate_noise``), ``edges`` (n_bands + 1,) the bands'
    edges as fractions of the sampling frequency (multiply by 1/dt for Hz).
    For white noise the levels agree to their sampling error; a response
    above the floor makes them fall with frequency.
    """
    a = np.asarray(acc, float)
    n = a.shape[0]
    edges = noise_band_edges(n, dt, cutoff)
    spectrum = np.fft.rfft(a - a.mean(axis=0), axis=0)
    bands = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        part = np.zeros_like(spectrum)
        part[lo:hi] = spectrum[lo:hi]
        x = np.fft.irfft(part, n, axis=0)
        bands.append(np.median(np.abs(x), axis=0) / _MAD_NORMAL / np.sqrt((hi - lo) / (n / 2)))
    return np.asarray(bands), edges / n


def estimate_noise(acc: Float[ArrayLike, "n_t n_ch"], dt: float | None = None, cutoff: float | None = None
                   ) -> Float[np.ndarray, " n_ch"]:
    """Per-column white-noise standard deviation, from the top of the record's white band.

    A sensor's noise is white, with a fraction ``w`` of its variance in a
    band of width ``w`` of the Nyquist band; the vehicle's own response sits
    mostly at low frequencies. Each of ``NOISE_BANDS`` equal bands of the
    upper three quarters of the white band is cut out of the record's DFT
    and transformed back, and its median absolute value gives
    ``σ_band = MAD/0.6745``, ``σ = σ_band/√w``; the estimate is the least
    of the bands' (``noise_band_levels``). The median keeps transients (the axles entering the span,
    spikes) from inflating it, as a spectral median would not (an impulse
    spreads over every frequency). The white band ends at the Nyquist
    frequency for point samples, at ``FILTER_FLAT`` of the logger's
    ``cutoff`` (Hz; ``dt`` s needed with it) for a filtered record.

    What it cannot tell apart is a response that is itself above the floor
    across that band: on the half car under a class A road at 1 kHz, the
    axles' response between 125 and 400 Hz is (docs' identification page);
    ``noise_whiteness`` tells when.
    """
    a = np.asarray(acc, float)
    sigma = np.min(noise_band_levels(a, dt, cutoff)[0], axis=0)
    # A noiseless (synthetic) record gives 0: floor it at a tiny fraction of the
    # signal so that the misfit weights stay finite.
    floor = 1e-9 * np.maximum(np.sqrt(np.mean(a**2, axis=0)), 1e-30)
    return np.maximum(sigma, floor)


#: Ratio of the highest to the lowest band level above which a record's white band is taken as not white.
WHITE_RATIO = 1.5
#: Standard deviation of log(MAD/0.6745) as a scale estimate from N normal samples, times √N (MAD's
#: asymptotic variance 1.36 σ²/N: Rousseeuw & Croux, 1993).
_MAD_LOG_SPREAD = 1.167


def noise_whiteness(acc: Float[ArrayLike, "n_t n_ch"], dt: float | None = None, cutoff: float | None = None
                    ) -> tuple[Float[np.ndarray, " n_ch"], Float[np.ndarray, " n_ch"]]:
    """Whether the band ``estimate_noise`` reads is white, per column: ``(ratio, limit)``, each (n_ch,).

    ``ratio``: the highest of the ``NOISE_BANDS`` band levels over the lowest
    (``noise_band_levels``): about 1 where the sensor's noise dominates the
    band. ``limit``: the ratio above which the band is not white, the larger
    of ``WHITE_RATIO`` and five standard deviations of the log-ratio of two
    white-noise band levels (``√2 · 1.167/√N`` for ``N`` real DFT degrees of
    freedom per band), so that a short record's sampling scatter is not
    read as a response. Above it the estimate is an upper bound.
    """
    levels, edges = noise_band_levels(acc, dt, cutoff)
    n = np.asarray(acc).shape[0]
    dof = 2.0 * (edges[1] - edges[0]) * n
    limit = max(WHITE_RATIO, math.exp(5.0 * math.sqrt(2.0) * _MAD_LOG_SPREAD / math.sqrt(dof)))
    low = np.maximum(levels.min(axis=0), 1e-300)
    return levels.max(axis=0) / low, np.full(levels.shape[1], limit)


def _lowpass_taps(ratio: float) -> np.ndarray:
    """Blackman-windowed sinc with cutoff ``0.5/ratio`` cycles per input sample, unit DC gain."""
    half = int(math.ceil(8.0 * ratio))
    n = np.arange(-half, half + 1)
    h = np.sinc(n / ratio) / ratio * np.blackman(2 * half + 1)
    return h / h.sum()


def odd_reflection(a, half: int, xp):
    """``a`` (n, …) extended by ``half`` rows at each end by odd reflection about its end samples.

    Keeps value and slope continuous, so that a filter adds no step at the
    record's ends. ``xp``: the array module (``numpy`` or ``jax.numpy``).
    """
    lo = 2.0 * a[:1] - a[half:0:-1]
    hi = 2.0 * a[-1:] - a[-2:-half - 2:-1]
    return xp.concatenate([lo, a, hi], axis=0)


def resample(acc: Float[ArrayLike, "n_t n_ch"], dt_old: float, dt_new: float
             ) -> tuple[Float[np.ndarray, "m n_ch"], float]:
    """Resample ``acc`` (n_t, n_ch) from step ``dt_old`` to the coarser ``dt_new``.

    Returns ``(resampled (m, n_ch), white-noise gain √Σh²)``; see
    ``Measurement.resample``.
    """
    a = np.asarray(acc, float)
    if dt_new < dt_old * (1.0 - 1e-9):
        raise ValueError(
            f"dt: the record is sampled every {dt_old:g} s and cannot be resampled to the finer model step "
            f"{dt_new:g} s (it holds nothing above its Nyquist frequency {0.5 / dt_old:g} Hz); use a model dt "
            f">= {dt_old:g} s")
    ratio = dt_new / dt_old
    h = _lowpass_taps(ratio)
    half = (h.size - 1) // 2
    if a.shape[0] <= half + 1:
        raise ValueError(f"vehicle_acceleration: {a.shape[0]} samples are too few to resample from {dt_old:g} s "
                         f"to {dt_new:g} s (need > {half + 1})")
    padded = odd_reflection(a, half, np)
    filtered = np.stack([np.convolve(padded[:, j], h, mode="valid") for j in range(a.shape[1])], axis=1)
    t_old = dt_old * np.arange(a.shape[0])
    m = int(math.floor(t_old[-1] / dt_new + 1e-9)) + 1
    t_new = dt_new * np.arange(m)
    out = np.stack([np.interp(t_new, t_old, filtered[:, j]) for j in range(a.shape[1])], axis=1)
    return out, float(np.sqrt(np.sum(h**2)))


def _uniform(t, acc, where):
    """Put samples at times ``t`` (increasing, starting <= half a step after 0) on ``k·step`` from 0.

    Returns ``(acc on the grid, step)`` with ``step`` the median time step;
    irregular stamps (or a start slightly off 0) are linearly interpolated.
    """
    steps = np.diff(t)
    med = float(np.median(steps))
    if t[0] > 0.5 * med + 1e-12:
        raise ValueError(
            f"{where}: the record starts at t = {t[0]:g} s; t = 0 must be the instant the first axle is at "
            "the left support (trim or shift the time column)")
    if np.count_nonzero(t >= -1e-9 * med) < 2:
        raise ValueError(f"{where}: fewer than 2 samples at t >= 0")
    if np.allclose(steps, med, rtol=1e-6, atol=0.0) and abs(t[0]) <= 1e-6 * med:
        return acc, med
    t_grid = med * np.arange(int(math.floor(t[-1] / med + 1e-9)) + 1)
    return np.stack([np.interp(t_grid, t, acc[:, j]) for j in range(acc.shape[1])], axis=1), med


def _check_time(t, where):
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"{where}: must be a 1-D array of at least 2 times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"{where}: holds a non-finite value (NaN or inf) at row {k}")
    steps = np.diff(t)
    if not np.all(steps > 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ValueError(
            f"{where}: times must increase strictly (non-monotonic time); row {k} has t = {t[k]:g} s after "
            f"t = {t[k - 1]:g} s")


def load_csv(path, speed, *, dt=None, time_column: str = "time", channels=None, vehicle=None,
             noise=None) -> Measurement:
    """Read a record from a CSV file with a header: a time column plus one column per channel.

    ``time_column``: header name of the time (s, t = 0 when the first axle is
    at the left support; earlier rows are dropped). ``channels``: the header
    names to read, which are also the DOF names (default: every other
    column); with ``vehicle`` they are checked against ``vehicle.dof_names``.
    ``dt`` (s): resample to this step (anti-aliased, coarser only); default
    the record's own step. Irregular time stamps are interpolated onto a
    uniform grid. ``speed`` m/s; ``noise`` optional per-channel σ.
    """
    path = Path(path)
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file, expected a header line") from None
        rows = [r for r in reader if r and any(c.strip() for c in r)]
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: duplicate column names in the header {header}")
    if time_column not in header:
        raise ValueError(f"time_column: {time_column!r} is not in the header {header} of {path}")
    names = tuple(h for h in header if h != time_column) if channels is None else tuple(channels)
    missing = [c for c in names if c not in header]
    if missing:
        raise ValueError(f"channels: {missing!r} not in the header {header} of {path} (missing columns)")
    if not names:
        raise ValueError(f"{path}: no channel columns besides {time_column!r}")
    if vehicle is not None:
        Measurement(1.0, 1.0, np.zeros((2, len(names))), names).channel_indices(vehicle.dof_names, where=str(path))
    cols = [header.index(time_column)] + [header.index(c) for c in names]
    data = np.empty((len(rows), len(cols)))
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise ValueError(f"{path}: row {i + 1} has {len(r)} fields, the header has {len(header)}")
        for j, c in enumerate(cols):
            text = r[c].strip()
            try:
                data[i, j] = float(text) if text else math.nan
            except ValueError:
                raise ValueError(f"{path}: row {i + 1}, column {header[c]!r}: {text!r} is not a number") from None
    for j, name in enumerate((time_column,) + names):
        bad = np.flatnonzero(~np.isfinite(data[:, j]))
        if bad.size:
            raise ValueError(f"{path}: column {name!r} holds NaN/missing values ({bad.size}), first at row "
                             f"{bad[0] + 1}")
    t = data[:, 0]
    _check_time(t, f"{path}: column {time_column!r}")
    acc, step = _uniform(t, data[:, 1:], f"{path}: column {time_column!r}")
    m = Measurement(speed, step, acc, names, noise)
    return m if dt is None else m.resample(dt)


def load_npz(path, speed=None, *, dt=None, noise=None) -> Measurement:
    """Read a record from an NPZ archive (as written by ``Measurement.save_npz``).

    Keys: ``vehicle_acceleration`` (n_t, n_channels); ``time`` (n_t,) s or
    ``dt`` (scalar, s); optional ``channels`` (names), ``speed`` (m/s,
    overridden by the argument), ``noise``, ``cutoff`` (Hz, the logger's
    anti-alias filter) and ``lane_offset`` (m). ``dt``: resample to this step.
    """
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        if "vehicle_acceleration" not in keys:
            raise ValueError(f"{path}: missing key 'vehicle_acceleration' (found {sorted(keys)})")
        acc = np.asarray(z["vehicle_acceleration"], float)
        if acc.ndim == 1:
            acc = acc[:, None]
        if speed is None:
            if "speed" not in keys:
                raise ValueError(f"speed: not given and no 'speed' key in {path}")
            speed = float(z["speed"])
        channels = tuple(str(c) for c in z["channels"]) if "channels" in keys else None
        estimate = False
        if noise is None and "noise" in keys:
            noise = np.asarray(z["noise"], float)
            estimate = bool(z["noise_is_estimate"]) if "noise_is_estimate" in keys else False
        cutoff = float(z["cutoff"]) if "cutoff" in keys else None
        lane = float(z["lane_offset"]) if "lane_offset" in keys else 0.0
        if "time" in keys:
            t = np.asarray(z["time"], float)
        elif "dt" in keys:
            t = float(z["dt"]) * np.arange(acc.shape[0])
        else:
            raise ValueError(f"{path}: missing key 'time' (or 'dt') (found {sorted(keys)})")
    if t.shape[0] != acc.shape[0]:
        raise ValueError(f"{path}: 'time' has {t.shape[0]} samples, 'vehicle_acceleration' {acc.shape[0]}")
    bad = np.argwhere(~np.isfinite(acc))
    if bad.size:
        raise ValueError(f"{path}: 'vehicle_acceleration' holds NaN/inf, first at sample {bad[0][0]}, "
                         f"channel {bad[0][1]}")
    _check_time(t, f"{path}: 'time'")
    acc, step = _uniform(t, acc, f"{path}: 'time'")
    m = Measurement(speed, step, acc, channels, noise, estimate, cutoff, lane)
    return m if dt is None else m.resample(dt)
