"""Matplotlib figures of simulated crossings. Each function returns the figure."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg",) and not _interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _interactive() -> bool:
    import sys

    return "ipykernel" in sys.modules


def plot_verification(result, midspan: float, title: str = ""):
    """Bridge midspan acceleration and vehicle body acceleration vs time (Abuodeh & Redmond's Fig. 8.4/8.5)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    t = np.asarray(result.t)
    ax1.plot(t, np.asarray(result.bridge_acceleration(midspan)), lw=0.8)
    ax1.set_ylabel("bridge midspan acc. (m/s²)")
    ax1.set_title(f"(a) {title}: acceleration at midspan")
    ax2.plot(t, np.asarray(result.vehicle_acceleration[:, 0]), lw=0.8, color="C1")
    ax2.set_ylabel(f"vehicle {result.dof_names[0]} acc. (m/s²)")
    ax2.set_xlabel("time (s)")
    ax2.set_title("(b) vehicle body acceleration")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return fig


# ------------------------------------------------------------------ helpers
def _midspan(result) -> list[float]:
    return [0.5 * float(np.asarray(result.length))]


def _deck_points(result, points) -> list[tuple[float, float]]:
    """(x, y) points (m) to draw on a deck result: the run's own by default (its response is kept there only)."""
    from ._io import deck_points

    pts = deck_points(result, points)  # the result files' rule: pairs among the run's own points
    if pts.size == 0:
        raise ValueError("points: a deck result is drawn at (x, y) points (m) its run computed "
                         "(SaveAt(bridge_points=...)); this run computed none")
    return [(float(x), float(y)) for x, y in pts]


def _point_label(x) -> str:
    return f"(x, y) = ({x[0]:g}, {x[1]:g}) m" if isinstance(x, tuple) else f"x = {x:g} m"


def _as_points(result, points) -> list:
    if result.n_elements == 0:
        return _deck_points(result, points)
    pts = _midspan(result) if points is None else [float(x) for x in np.atleast_1d(np.asarray(points, float))]
    L = float(np.asarray(result.length))
    if not pts or not all(np.isfinite(x) and 0.0 <= x <= L for x in pts):
        raise ValueError(f"points: must be bridge positions in [0, {L:g}] m, got {pts!r}")
    return pts


def intervals(mask, t) -> list[tuple[float, float]]:
    """Contiguous runs of ``True`` in ``mask`` (n_t,) as (t_start, t_end) pairs (s).

    A run that ends at sample k is closed at ``t[k + 1]`` (the next sample), so
    that a single flagged sample still spans one time step.
    """
    m = np.asarray(mask, bool)
    t = np.asarray(t, float)
    if not m.any():
        return []
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(t[s], t[min(e, t.size - 1)]) for s, e in zip(starts, ends)]


def _shade_on_bridge(ax, result):
    """Light band: the time the first axle is on the span (drive-by signals are read there)."""
    spans = intervals(np.asarray(result.on_bridge)[:, 0], result.t)
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="0.92", zorder=0, label="first axle on bridge" if i == 0 else None)


def _rotational(name: str) -> bool:
    return name == "pitch"


def _dt(result) -> float:
    t = np.asarray(result.t)
    return float(t[1] - t[0])


def spectrum_peaks(f, amp, n_peaks: int, record: float, f_max: float | None = None,
                   min_fraction: float = 0.1) -> list[int]:
    """Indices (ascending frequency) of the ``n_peaks`` largest local maxima of a spectrum.

    ``record`` is the signal duration (s): maxima closer than 1.5/record Hz to
    a larger one lie within its main lobe and are skipped; maxima below
    ``min_fraction`` of the largest (most side lobes) too. DC is excluded,
    and so is everything above ``f_max`` Hz.
    """
    f, amp = np.asarray(f), np.asarray(amp)
    hi = f.size if f_max is None else int(np.searchsorted(f, f_max, side="right"))
    idx = np.arange(1, max(min(hi, f.size - 1), 1))
    local = idx[(amp[idx] > amp[idx - 1]) & (amp[idx] >= amp[idx + 1])] if idx.size else idx
    if local.size:
        local = local[amp[local] >= min_fraction * amp[local].max()]
    chosen: list[int] = []
    for k in local[np.argsort(amp[local])[::-1]]:
        if all(abs(f[k] - f[c]) >= 1.5 / record for c in chosen):
            chosen.append(int(k))
        if len(chosen) == n_peaks:
            break
    return sorted(chosen, key=lambda k: f[k])


def _spectrum_axes(ax, signal, dt, label, color, n_peaks, f_max, bridge_f, zero_pad=True):
    from ._spectrum import amplitude_spectrum

    x = np.asarray(signal, float)
    # Zero padding to the next power of two refines the frequency grid (as Abuodeh & Redmond do for the vehicle).
    n_fft = 1 << int(np.ceil(np.log2(max(x.size, 2)))) if zero_pad else x.size
    f, a = amplitude_spectrum(x, dt, n_fft=n_fft)
    keep = f <= f_max
    ax.plot(f[keep], a[keep], lw=0.9, color=color, label=label)
    for k in spectrum_peaks(f, a, n_peaks, x.size * dt, f_max):
        ax.plot(f[k], a[k], "v", color=color, ms=6)
        ax.annotate(f"{f[k]:.4g} Hz", (f[k], a[k]), xytext=(3, 4), textcoords="offset points", fontsize=8,
                    color=color)
    top = max(float(a[keep].max()) if keep.any() else 0.0, ax.get_ylim()[1] / 1.15)
    ax.set_ylim(0.0, 1.15 * top if top > 0 else 1.0)
    for i, fb in enumerate(bridge_f):
        if fb <= f_max:
            ax.axvline(fb, color="0.5", ls=":", lw=0.8, label="bridge f$_n$" if i == 0 else None)
    ax.set_xlim(0.0, f_max)
    ax.set_xlabel("frequency (Hz)")
    ax.grid(alpha=0.3)


def _bridge_frequencies(result, n=3) -> np.ndarray:
    w2 = np.sort(np.asarray(result.modal_stiffness))[:n]
    return np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi)


def _default_f_max(result) -> float:
    nyquist = 0.5 / _dt(result)
    return float(min(nyquist, max(25.0, 5.0 * _bridge_frequencies(result, 1)[0])))


def _draw_bridge(ax, result, points, what="acceleration"):
    t = np.asarray(result.t)
    fn = {"acceleration": result.bridge_acceleration, "displacement": result.bridge_displacement,
          "velocity": result.bridge_velocity}[what]
    scale, unit = (1e3, "mm") if what == "displacement" else (1.0, "m/s²" if what == "acceleration" else "m/s")
    values = np.asarray(fn(np.asarray(points)))
    for k, x in enumerate(points):
        ax.plot(t, scale * values[:, k], lw=0.8, label=_point_label(x))
    ax.set_ylabel(f"bridge {what} ({unit})")
    _shade_on_bridge(ax, result)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)


def _draw_vehicle(ax, result):
    t = np.asarray(result.t)
    acc = np.asarray(result.vehicle_acceleration)
    names = list(result.dof_names)
    if not names:
        ax.text(0.5, 0.5, "moving forces only: no vehicle DOFs", ha="center", va="center", transform=ax.transAxes)
    for i, name in enumerate(names):
        unit = "rad/s²" if _rotational(name) else "m/s²"
        ax.plot(t, acc[:, i], lw=0.8, label=f"{name} ({unit})")
    ax.set_ylabel("vehicle acceleration")
    _shade_on_bridge(ax, result)
    if names:
        ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)


def _draw_contact(ax, result):
    t = np.asarray(result.t)
    p = np.asarray(result.contact_force)
    lift = np.asarray(result.lift_off)
    static = np.asarray(result.static_load)
    for j in range(p.shape[1]):
        line, = ax.plot(t, 1e-3 * p[:, j], lw=0.8, label=f"axle {j + 1}")
        ax.axhline(1e-3 * static[j], color=line.get_color(), ls="--", lw=0.6)
    spans = intervals(lift.any(axis=1), t)
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="C3", alpha=0.25, lw=0, label="lift-off" if i == 0 else None)
    ax.set_ylabel("contact force (kN)")
    ax.set_title(f"tyre forces (dashed: static); lift-off intervals: {len(spans)}", fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return spans


# ------------------------------------------------------------------ figures
def plot_time_histories(result, points=None):
    """Bridge displacement (mm) and acceleration (m/s²) at ``points`` (m, default midspan)
    and the vehicle accelerations (m/s², pitch rad/s²) against time (s). Returns the figure."""
    plt = _plt()
    pts = _as_points(result, points)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True, constrained_layout=True)
    _draw_bridge(axes[0], result, pts, "displacement")
    axes[0].set_title("(a) bridge deflection (static sag included)")
    _draw_bridge(axes[1], result, pts, "acceleration")
    axes[1].set_title("(b) bridge acceleration")
    _draw_vehicle(axes[2], result)
    axes[2].set_title("(c) vehicle accelerations (absolute, gravity excluded)")
    axes[2].set_xlabel("time (s)")
    return fig


def plot_spectra(result, points=None, n_peaks: int = 3, f_max: float | None = None, dof: int = 0,
                 zero_pad: bool = True):
    """One-sided amplitude spectra |X|/N of the vehicle acceleration (DOF ``dof``) and of the
    bridge acceleration at ``points`` (m), the ``n_peaks`` largest peaks marked with their
    frequency (Hz) and the first bridge frequencies dotted. ``f_max`` Hz (default
    max(25 Hz, 5 f₁), at most Nyquist); ``zero_pad`` pads each record to the next power of
    two (finer grid, same |X|/N normalisation by the record length). Returns the figure."""
    plt = _plt()
    pts = _as_points(result, points)
    f_max = _default_f_max(result) if f_max is None else float(f_max)
    if not (np.isfinite(f_max) and f_max > 0):
        raise ValueError(f"f_max: must be > 0 Hz, got {f_max!r}")
    if isinstance(n_peaks, bool) or not isinstance(n_peaks, (int, np.integer)) or n_peaks < 0:
        raise ValueError(f"n_peaks: must be an integer >= 0, got {n_peaks!r}")
    dt = _dt(result)
    fb = _bridge_frequencies(result)
    names = list(result.dof_names)
    n_rows = 2 if names else 1
    fig, axes = plt.subplots(n_rows, 1, figsize=(8, 3.2 * n_rows), constrained_layout=True, squeeze=False)
    axes = axes[:, 0]
    if names:
        if not 0 <= dof < len(names):
            raise ValueError(f"dof: must be in [0, {len(names) - 1}] (one of {names}), got {dof!r}")
        unit = "rad/s²" if _rotational(names[dof]) else "m/s²"
        _spectrum_axes(axes[0], np.asarray(result.vehicle_acceleration)[:, dof], dt, f"vehicle {names[dof]}", "C1",
                       n_peaks, f_max, fb, zero_pad)
        axes[0].set_ylabel(f"|X|/N ({unit})")
        axes[0].set_title(f"(a) vehicle {names[dof]} acceleration spectrum")
        axes[0].legend(fontsize=8, loc="upper right")
    acc = np.asarray(result.bridge_acceleration(np.asarray(pts)))
    ax = axes[-1]
    for k, x in enumerate(pts):
        _spectrum_axes(ax, acc[:, k], dt, _point_label(x), f"C{k}", n_peaks, f_max, fb if k == 0 else [], zero_pad)
    ax.set_ylabel("|X|/N (m/s²)")
    ax.set_title(f"({'b' if names else 'a'}) bridge acceleration spectrum")
    ax.legend(fontsize=8, loc="upper right")
    return fig


def plot_contact(result):
    """Tyre contact forces (kN) per axle against time, static loads dashed, lift-off
    intervals (force below 0.1 % of the static load) shaded. Returns the figure."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
    _draw_contact(ax, result)
    ax.set_xlabel("time (s)")
    return fig


def plot_road(road):
    """Road elevation (mm) against x (m): a ``vbijax.Profile``, or the road each
    axle of a ``vbijax.Result`` met (the bridge span shaded). Returns the figure."""
    from ._road import Profile
    from ._simulate import Result

    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3), constrained_layout=True)
    if isinstance(road, Profile):
        ax.plot(np.asarray(road.x), 1e3 * np.asarray(road.elevation), lw=0.8, label="profile")
    elif isinstance(road, Result):
        x, r = np.asarray(road.axle_position), np.asarray(road.road_elevation)
        for j in range(x.shape[1]):
            ax.plot(x[:, j], 1e3 * r[:, j], lw=0.8, label=f"under axle {j + 1}")
        ax.axvspan(0.0, float(np.asarray(road.length)), color="0.92", zorder=0, label="bridge")
    else:
        raise ValueError(f"road: must be a vb.Profile or a vb.Result, got {type(road).__name__}")
    ax.set_xlabel("x (m, from the left support)")
    ax.set_ylabel("road elevation (mm)")
    ax.set_title("road profile")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return fig


def plot_summary(result, points=None):
    """Four panels: bridge and vehicle accelerations, the vehicle (or bridge) spectrum with
    its peaks, and the contact forces with lift-off shaded. Returns the figure."""
    plt = _plt()
    pts = _as_points(result, points)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    _draw_bridge(axes[0, 0], result, pts, "acceleration")
    axes[0, 0].set_title("bridge acceleration")
    _draw_vehicle(axes[0, 1], result)
    axes[0, 1].set_title("vehicle accelerations")
    f_max, dt, fb = _default_f_max(result), _dt(result), _bridge_frequencies(result)
    if result.dof_names:
        sig, label = np.asarray(result.vehicle_acceleration)[:, 0], f"vehicle {result.dof_names[0]}"
    else:
        sig, label = np.asarray(result.bridge_acceleration(pts[0])), f"bridge {_point_label(pts[0])}"
    _spectrum_axes(axes[1, 0], sig, dt, label, "C1", 3, f_max, fb)
    axes[1, 0].set_ylabel("|X|/N")
    axes[1, 0].set_title(f"{label} acceleration spectrum")
    axes[1, 0].legend(fontsize=8, loc="upper right")
    _draw_contact(axes[1, 1], result)
    for ax in (axes[0, 0], axes[0, 1], axes[1, 1]):
        ax.set_xlabel("time (s)")
    return fig


#: Figure kinds of ``vbijax plot --kind``.
FIGURES = {"summary": plot_summary, "histories": plot_time_histories, "spectra": plot_spectra,
           "contact": plot_contact, "road": plot_road}


# ------------------------------------------------------------------ sweeps
def sweep_features(sweep: dict, labels: dict, channel: str = "vehicle_acceleration", dof: int = 0,
                   f_band=None) -> dict:
    """Damage features of each crossing of a sweep, against its healthy reference.

    ``sweep``: what ``vbijax.sweep`` / ``vbijax.load_sweep`` return;
    ``labels``: per crossing ``location`` (m, ``None`` healthy), ``severity``,
    ``speed`` and ``seed`` (as ``vbijax.SweepPlan`` gives them). The
    reference of a crossing is the healthy one at the same speed and road.
    Returns ``change`` (n,) % — RMS of the difference over the RMS of the
    reference (common samples) — and ``shift`` (n,) Hz — change of the
    largest spectral peak within ``f_band`` (Hz; default the whole spectrum),
    located on an 8× zero-padded spectrum and refined between its lines by a
    parabola through the log amplitudes.
    """
    from ._spectrum import amplitude_spectrum

    if channel not in _sweep_channels(sweep):
        raise ValueError(f"channel: {channel!r} is not in the sweep (it has {', '.join(_sweep_channels(sweep))})")
    data = np.asarray(sweep[channel], float)
    if data.ndim == 3:
        if not 0 <= dof < data.shape[2]:
            raise ValueError(f"dof: must be in [0, {data.shape[2] - 1}] for {channel!r}, got {dof!r}")
        data = data[:, :, dof]
    n = data.shape[0]
    for key in ("location", "severity", "speed", "seed"):
        if len(labels.get(key, ())) != n:
            raise ValueError(f"labels.{key}: need one entry per crossing ({n})")
    counts = np.asarray(sweep.get("n_samples", np.full(n, data.shape[1])), int)
    t = np.asarray(sweep["t"], float)
    dt = float(t[1] - t[0])
    ref_of = {}
    for i in range(n):
        if labels["location"][i] is None:
            ref_of[(labels["speed"][i], labels["seed"][i])] = i
    if not ref_of:
        raise ValueError("labels: the sweep has no healthy crossing to compare with (sweep.healthy = true)")

    def peak(x):
        n_fft = 8 << int(np.ceil(np.log2(max(x.size, 2))))
        f, a = amplitude_spectrum(x - x.mean(), dt, n_fft=n_fft)
        mask = f > 0 if f_band is None else (f >= f_band[0]) & (f <= f_band[1])
        if not mask.any():
            raise ValueError(f"f_band: no spectral line within {f_band!r} Hz")
        k = int(np.flatnonzero(mask)[np.argmax(a[mask])])
        if 0 < k < f.size - 1 and np.all(a[k - 1:k + 2] > 0):
            # Sub-bin position: the vertex of the parabola through the log amplitudes around the maximum.
            lm, l0, lp = np.log(a[k - 1:k + 2])
            denom = lm - 2.0 * l0 + lp
            if denom < 0:
                return float(f[k] + 0.5 * (lm - lp) / denom * (f[1] - f[0]))
        return float(f[k])

    change, shift = np.zeros(n), np.zeros(n)
    for i in range(n):
        j = ref_of.get((labels["speed"][i], labels["seed"][i]))
        if j is None:
            raise ValueError(f"labels: crossing {i} (speed {labels['speed'][i]}, seed {labels['seed'][i]}) has no "
                             "healthy reference at its speed and road")
        m = min(counts[i], counts[j])
        x, ref = data[i, :m], data[j, :m]
        change[i] = 100.0 * np.sqrt(np.mean((x - ref) ** 2)) / max(np.sqrt(np.mean(ref ** 2)), 1e-300)
        shift[i] = peak(x) - peak(ref)
    return {"change": change, "shift": shift}


def _sweep_channels(sweep):
    from ._saveat import CHANNELS

    return [k for k in sweep if k in CHANNELS]


def plot_sweep(sweep: dict, labels: dict, channel: str = "vehicle_acceleration", dof: int = 0, f_band=None):
    """Sweep summary: the response change (%) and the spectral-peak shift (Hz) against
    damage location (m; on a deck (girder, location), from ``labels["girder"]``) and severity
    (EI loss, %), averaged over speeds and roads.

    Arguments as ``sweep_features``. Returns the figure (two heat maps).
    """
    plt = _plt()
    feats = sweep_features(sweep, labels, channel, dof, f_band)
    damaged = [i for i, loc in enumerate(labels["location"]) if loc is not None]
    if not damaged:
        raise ValueError("labels: the sweep has no damaged crossing")
    # On a deck a column is a (girder, location) pair: zones at one station in different girders differ.
    girder = labels.get("girder")
    column = [(girder[i] if girder else 0, labels["location"][i]) for i in range(len(labels["location"]))]
    locs = sorted({column[i] for i in damaged})
    sevs = sorted({labels["severity"][i] for i in damaged})
    grids = {}
    for name in ("change", "shift"):
        total, count = np.zeros((len(sevs), len(locs))), np.zeros((len(sevs), len(locs)))
        for i in damaged:
            r, c = sevs.index(labels["severity"][i]), locs.index(column[i])
            total[r, c] += feats[name][i]
            count[r, c] += 1
        grids[name] = total / np.maximum(count, 1)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    band = "" if f_band is None else f" within {f_band[0]:.3g}–{f_band[1]:.3g} Hz"
    titles = {"change": "response change vs healthy (RMS, %)", "shift": f"spectral peak shift{band} (Hz)"}
    for ax, name in zip(axes, ("change", "shift")):
        g = grids[name]
        lim = np.abs(g).max() if name == "shift" else None
        im = ax.imshow(g, origin="lower", aspect="auto", cmap="viridis" if name == "change" else "coolwarm",
                       vmin=None if lim is None else -lim, vmax=lim)
        ax.set_xticks(range(len(locs)), [f"g{g}: {x:g}" if girder else f"{x:g}" for g, x in locs])
        ax.set_yticks(range(len(sevs)), [f"{100 * s:g}" for s in sevs])
        ax.set_xlabel("girder: damage zone centre (m)" if girder else "damage zone centre (m)")
        ax.set_ylabel("EI loss (%)")
        ax.set_title(titles[name], fontsize=10)
        for r in range(len(sevs)):
            for c in range(len(locs)):
                ax.text(c, r, f"{g[r, c]:.3g}", ha="center", va="center", fontsize=7,
                        color="w" if name == "change" else "k")
        fig.colorbar(im, ax=ax)
    label = channel if np.asarray(sweep[channel]).ndim == 2 else f"{channel}[{dof}]"
    fig.suptitle(f"sweep of {len(labels['location'])} crossings: {label}", fontsize=11)
    return fig
