"""Figures: each returns a matplotlib figure that shows what its inputs hold.

A synthetic result with known content (a 3 Hz bridge mode, a 5 Hz body
acceleration, two lift-off intervals) makes the checks exact and cheap.
"""

import math
import re

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import vbijax as vb  # noqa: E402
from vbijax import _plot  # noqa: E402

L, DT, N_T = 20.0, 0.005, 801


def synthetic(lift=((1.0, 1.2), (2.5, 2.6)), dof_names=("body", "pitch")):
    """A Result over 4 s: one bridge mode of 2 elements (sine shape), modal acceleration
    sin(2π·3t); vehicle DOF 0 acceleration 0.5·sin(2π·5t); axle 2's force zero in ``lift``."""
    t = DT * np.arange(N_T)
    # Nodal values of sin(πx/L) at x = 0, L/2, L: deflections 0, 1, 0 and slopes π/L, 0, −π/L.
    shape = np.array([[0.0], [math.pi / L], [1.0], [0.0], [0.0], [-math.pi / L]])
    q = np.sin(2 * math.pi * 3.0 * t)[:, None]
    n_v = len(dof_names)
    acc_v = np.zeros((N_T, n_v))
    if n_v:
        acc_v[:, 0] = 0.5 * np.sin(2 * math.pi * 5.0 * t)
    static = np.array([1e4, 2e4])
    force = np.tile(static, (N_T, 1))
    for a, b in lift:
        force[(t >= a) & (t < b), 1] = 0.0
    x = np.stack([10.0 * t - 2.0, 10.0 * t - 5.0], axis=1)
    road = 1e-3 * np.sin(x)
    return vb.Result(
        t=t, axle_position=x, vehicle_displacement=np.zeros((N_T, n_v)), vehicle_velocity=np.zeros((N_T, n_v)),
        vehicle_acceleration=acc_v, contact_force=force, contact_displacement=road, road_elevation=road,
        modal_displacement=-1e-3 * q, modal_velocity=q, modal_acceleration=q,
        modal_stiffness=np.array([(2 * math.pi * 3.0) ** 2]), mode_shapes=shape, length=np.array(L),
        static_load=static, contact_residual=np.zeros(N_T), n_elements=2, dof_names=tuple(dof_names),
    )


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def peak_labels(ax):
    return [float(m.group(1)) for t in ax.texts if (m := re.fullmatch(r"([\d.]+) Hz", t.get_text()))]


def test_intervals():
    t = np.arange(8.0)
    assert _plot.intervals([0, 1, 1, 0, 0, 1, 0, 1], t) == [(1.0, 3.0), (5.0, 6.0), (7.0, 7.0)]
    assert _plot.intervals(np.zeros(8, bool), t) == []
    assert _plot.intervals(np.ones(8, bool), t) == [(0.0, 7.0)]


def test_spectrum_peaks_skip_side_lobes():
    f = np.linspace(0.0, 10.0, 1001)
    amp = np.exp(-((f - 3.0) / 0.05) ** 2) + 0.5 * np.exp(-((f - 3.2) / 0.05) ** 2) \
        + 0.3 * np.exp(-((f - 7.0) / 0.05) ** 2)
    # With a 2 s record, lines closer than 0.75 Hz are one peak: 3.2 Hz is dropped, 7 Hz kept.
    assert [round(f[k], 2) for k in _plot.spectrum_peaks(f, amp, 3, record=2.0)] == [3.0, 7.0]
    assert [round(f[k], 2) for k in _plot.spectrum_peaks(f, amp, 3, record=20.0)] == [3.0, 3.2, 7.0]
    assert _plot.spectrum_peaks(f, amp, 3, record=2.0, f_max=5.0) == [300]
    # Maxima under 10 % of the largest are not marked.
    assert _plot.spectrum_peaks(f, amp, 3, record=2.0, min_fraction=0.4) == [300]


def test_time_histories_show_the_signals():
    res = synthetic()
    fig = vb.plot_time_histories(res, points=[10.0, 5.0])
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    disp_ax, acc_ax, veh_ax = fig.axes
    mid, quarter = acc_ax.get_lines()[:2]
    np.testing.assert_allclose(mid.get_ydata(), np.sin(2 * math.pi * 3.0 * res.t), atol=1e-12)
    # Quarter span of the Hermite-interpolated sine: the cubic through the nodal values and slopes.
    assert np.max(np.abs(quarter.get_ydata())) == pytest.approx(0.5 + math.pi / 16, rel=1e-9)
    np.testing.assert_allclose(disp_ax.get_lines()[0].get_ydata(), -np.sin(2 * math.pi * 3.0 * res.t), atol=1e-12)
    assert "mm" in disp_ax.get_ylabel()
    labels = [line.get_label() for line in veh_ax.get_lines()]
    assert labels == ["body (m/s²)", "pitch (rad/s²)"]


def test_spectra_mark_the_peaks():
    fig = vb.plot_spectra(synthetic(), n_peaks=1)
    veh_ax, bridge_ax = fig.axes
    # Zero-padded to 1024 points at 200 Hz: the grid is 0.195 Hz, the line sits within half a bin.
    (fv,) = peak_labels(veh_ax)
    (fb,) = peak_labels(bridge_ax)
    assert abs(fv - 5.0) < 0.1 and abs(fb - 3.0) < 0.1
    assert veh_ax.get_xlim() == (0.0, 25.0)
    # The bridge frequency from the modal stiffness is drawn dotted.
    assert any(np.allclose(line.get_xdata(), 3.0) for line in bridge_ax.get_lines() if line.get_linestyle() == ":")
    fig = vb.plot_spectra(synthetic(), n_peaks=3, f_max=4.0, zero_pad=False)
    assert peak_labels(fig.axes[0]) == [] and fig.axes[0].get_xlim() == (0.0, 4.0)
    (fb,) = peak_labels(fig.axes[1])
    assert fb == pytest.approx(3.0, abs=0.01)  # 801 samples: the line is 0.01 bins off the grid


def test_spectra_without_vehicle_dofs():
    fig = vb.plot_spectra(synthetic(dof_names=()), n_peaks=1)
    assert len(fig.axes) == 1 and peak_labels(fig.axes[0])[0] == pytest.approx(3.0, abs=0.1)


def test_contact_shades_each_lift_off_interval():
    fig = vb.plot_contact(synthetic())
    (ax,) = fig.axes
    shaded = [p for p in ax.patches if p.get_label() == "lift-off" or p.get_facecolor()[:3] ==
              matplotlib.colors.to_rgb("C3")]
    assert len(shaded) == 2
    spans = sorted((p.get_x(), p.get_x() + p.get_width()) for p in shaded)
    np.testing.assert_allclose(spans, [(1.0, 1.2), (2.5, 2.6)], atol=1e-9)
    assert ax.get_title().endswith("lift-off intervals: 2")
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), 10.0)  # kN
    assert not [p for p in vb.plot_contact(synthetic(lift=())).axes[0].patches if p.get_label() == "lift-off"]


def test_road_profile_and_result():
    x = np.linspace(-5.0, 30.0, 8)
    fig = vb.plot_road(vb.Profile(x, 1e-3 * x))
    np.testing.assert_allclose(fig.axes[0].get_lines()[0].get_ydata(), x)  # mm
    fig = vb.plot_road(synthetic())
    lines = fig.axes[0].get_lines()
    assert len(lines) == 2  # one trace per axle
    np.testing.assert_allclose(lines[1].get_xdata(), 10.0 * np.asarray(synthetic().t) - 5.0)
    with pytest.raises(ValueError, match="road: must be a vb.Profile or a vb.Result, got str"):
        vb.plot_road("A")


def test_summary_and_bad_arguments():
    fig = vb.plot_summary(synthetic())
    assert len(fig.axes) == 4
    # The largest peak is marked; with the 10 % floor at most the first side lobes beside it.
    labels = peak_labels(fig.axes[2])
    assert any(abs(f - 5.0) < 0.1 for f in labels) and all(abs(f - 5.0) < 1.0 for f in labels)
    with pytest.raises(ValueError, match=r"points: must be bridge positions in \[0, 20\] m"):
        vb.plot_time_histories(synthetic(), points=[25.0])
    with pytest.raises(ValueError, match="f_max: must be > 0 Hz"):
        vb.plot_spectra(synthetic(), f_max=-1.0)
    with pytest.raises(ValueError, match=r"dof: must be in \[0, 1\]"):
        vb.plot_spectra(synthetic(), dof=2)
    with pytest.raises(ValueError, match="n_peaks: must be an integer >= 0"):
        vb.plot_spectra(synthetic(), n_peaks=1.5)


def test_every_figure_saves(tmp_path):
    """Each figure written to PNG reads back at its size in pixels, with lines drawn on it."""
    import matplotlib.image

    res = synthetic()
    for name, fn in _plot.FIGURES.items():
        fig = fn(res)
        fig.savefig(tmp_path / f"{name}.png", dpi=40)
        image = matplotlib.image.imread(tmp_path / f"{name}.png")
        width, height = fig.get_size_inches() * 40
        assert image.shape[:2] == (round(height), round(width)), name
        # Not a blank canvas: dark pixels (axes, lines, text) cover a visible share of it.
        dark = np.mean(image[..., :3].mean(axis=-1) < 0.5)
        assert 0.005 < dark < 0.5, (name, dark)


def synthetic_sweep():
    """Healthy: sin(2π·3t); crossing 1: 1.1× it (10 % change); crossing 2: sin(2π·3.25t); 2 speeds."""
    t = 0.01 * np.arange(801)
    base = np.sin(2 * math.pi * 3.0 * t)
    rows = [base, 1.1 * base, np.sin(2 * math.pi * 3.25 * t)] * 2
    data = np.stack(rows)[:, :, None] * np.array([1.0, -2.0])  # two DOFs
    data[3:] *= 2.0  # the second speed scales everything: the relative features stay
    sweep = {"vehicle_acceleration": data, "t": t, "n_samples": np.full(6, 801)}
    labels = {"location": [None, 5.0, 10.0] * 2, "severity": [0.0, 0.2, 0.2] * 2, "speed": [8.0] * 3 + [12.0] * 3,
              "seed": [None] * 6}
    return sweep, labels


def test_sweep_features_are_relative_to_the_healthy_crossing():
    sweep, labels = synthetic_sweep()
    feats = _plot.sweep_features(sweep, labels, dof=1)
    np.testing.assert_allclose(feats["change"][[0, 1, 3, 4]], [0.0, 10.0, 0.0, 10.0], atol=1e-9)
    # An 8x zero-padded spectrum of an 8 s record: a 0.25 Hz shift to within its 0.0125 Hz grid.
    np.testing.assert_allclose(feats["shift"][[0, 1, 2, 5]], [0.0, 0.0, 0.25, 0.25], atol=0.0125)
    with pytest.raises(ValueError, match="no healthy crossing"):
        _plot.sweep_features(sweep, {**labels, "location": [1.0] * 6})
    with pytest.raises(ValueError, match=r"dof: must be in \[0, 1\]"):
        _plot.sweep_features(sweep, labels, dof=2)
    with pytest.raises(ValueError, match="channel: 'midspan_acceleration' is not in the sweep"):
        _plot.sweep_features(sweep, labels, channel="midspan_acceleration")


def test_plot_sweep_maps_location_and_severity():
    sweep, labels = synthetic_sweep()
    fig = vb.plot_sweep(sweep, labels, f_band=(2.0, 4.0))
    change_ax, shift_ax = fig.axes[:2]  # then their colour bars
    np.testing.assert_allclose(change_ax.images[0].get_array(), [[10.0, 100 * np.sqrt(np.mean(
        (np.sin(2 * math.pi * 3.25 * sweep["t"]) - np.sin(2 * math.pi * 3.0 * sweep["t"])) ** 2)) / np.sqrt(
        np.mean(np.sin(2 * math.pi * 3.0 * sweep["t"]) ** 2))]], rtol=1e-9)
    assert [t.get_text() for t in change_ax.get_xticklabels()] == ["5", "10"]
    assert [t.get_text() for t in change_ax.get_yticklabels()] == ["20"]
    assert "2–4 Hz" in shift_ax.get_title()
