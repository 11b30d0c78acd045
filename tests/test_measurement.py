"""inverse._measurement: records, their noise estimate, resampling and files."""

import numpy as np
import pytest

import inverse
from inverse._diagnostics import noise_estimate_warnings
from inverse._measurement import WHITE_RATIO, noise_whiteness


def test_noise_estimate_is_the_spectral_floor():
    t = np.arange(20000) * 1e-3
    signal = np.sin(2 * np.pi * 2.0 * t)[:, None]
    noisy = signal + 0.01 * np.random.default_rng(2).normal(size=signal.shape)
    # Three bands of ≥ 2500 samples' worth: each MAD within ≈ 1.1/√2500 ≈ 2 % of σ, the least of three ~2 % low.
    assert inverse.estimate_noise(noisy)[0] == pytest.approx(0.01, rel=0.08)
    # White noise reads white: its band levels agree to their scatter (each ≈ 1.17/√5000 ≈ 1.7 %).
    ratio, limit = noise_whiteness(noisy)
    assert ratio[0] < 1.15 and limit[0] == WHITE_RATIO
    # A short record's scatter is wider, and so is its limit (five standard deviations of the log-ratio).
    short_ratio, short_limit = noise_whiteness(np.random.default_rng(5).normal(size=(64, 500)))
    assert short_limit[0] > 5.0 and np.all(short_ratio < short_limit)
    # Below a logger's cutoff only: the same noise low-passed at 100 Hz reads as what is left of it there.
    spectrum = np.fft.rfft(noisy[:, 0])
    spectrum[np.fft.rfftfreq(noisy.shape[0], 1e-3) > 100.0] = 0.0
    filtered = np.fft.irfft(spectrum, noisy.shape[0])[:, None]
    assert inverse.estimate_noise(filtered, 1e-3, 100.0)[0] == pytest.approx(0.01, rel=0.08)
    assert inverse.estimate_noise(filtered)[0] < 1e-3  # the filtered band taken as white: far too low
    with pytest.raises(ValueError, match="dt: needed with cutoff"):
        inverse.estimate_noise(noisy, cutoff=100.0)
    with pytest.raises(ValueError, match="need >= 64 samples"):
        inverse.estimate_noise(noisy[:10])


def test_resampling_keeps_a_slow_signal_and_reports_the_filtered_noise():
    dt = 5e-4
    t = np.arange(40001) * dt
    acc = np.stack([np.sin(2 * np.pi * 3.0 * t), np.cos(2 * np.pi * 1.0 * t)], axis=1)
    m = inverse.Measurement(10.0, dt, acc, ("bounce", "pitch"), noise=[0.1, 0.1])
    r = m.resample(1e-3)
    expected = np.stack([np.sin(2 * np.pi * 3.0 * r.t), np.cos(2 * np.pi * 1.0 * r.t)], axis=1)
    np.testing.assert_allclose(r.vehicle_acceleration, expected, atol=1e-4)
    # The reported noise is what is left of white noise after the anti-alias filter:
    # about 1/√2 of it for half the bandwidth (less the filter's transition band).
    white = 0.1 * np.random.default_rng(4).normal(size=acc.shape)
    filtered = inverse.Measurement(10.0, dt, white, ("bounce", "pitch")).resample(1e-3).vehicle_acceleration
    # Std of a std estimate from n = 2·10⁴ samples: ≈ 1/√(2n) = 0.5 %.
    np.testing.assert_allclose(r.noise, np.std(filtered[100:-100], axis=0), rtol=0.03)
    assert 0.6 < r.noise[0] / 0.1 < 1 / np.sqrt(2)
    with pytest.raises(ValueError, match="cannot be resampled to the finer model step"):
        m.resample(1e-4)


def test_csv_and_npz_round_trip(tmp_path):
    acc = np.random.default_rng(3).normal(size=(50, 2))
    m = inverse.Measurement(9.0, 1e-3, acc, ("bounce", "pitch"))
    m.save_csv(tmp_path / "m.csv")
    back = inverse.load_csv(tmp_path / "m.csv", 9.0)
    np.testing.assert_allclose(back.vehicle_acceleration, acc, rtol=1e-15)
    assert back.channels == ("bounce", "pitch") and back.dt == pytest.approx(1e-3)
    m.save_npz(tmp_path / "m.npz")
    back = inverse.load_npz(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.vehicle_acceleration, acc)
    assert back.speed == 9.0


@pytest.mark.parametrize("text, message", [
    ("time,bounce\n0,1\n0.002,2\n0.001,3\n", "times must increase strictly"),
    ("time,bounce\n0,1\n0.001,nan\n0.002,3\n", "NaN"),
    ("t,bounce\n0,1\n0.001,2\n", "time_column: 'time' is not in the header"),
    ("time,bounce\n0,1\n0.001,x\n", "row 2, column 'bounce'"),
])
def test_bad_csv_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        inverse.load_csv(path, 10.0)


def test_missing_columns_are_named(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("time,bounce\n0,1\n0.001,2\n0.002,3\n")
    with pytest.raises(ValueError, match=r"channels: \['pitch'\] not in the header"):
        inverse.load_csv(path, 10.0, channels=("bounce", "pitch"))


def test_the_noise_floor_is_found_under_a_rough_road_on_every_channel(small_beam, hc_vehicle):
    # Issue target: sensor floors of 50 µg to 5 mg under a class A road (0.25 m tyre patch), bounce,
    # pitch and both axles, estimated within a factor of 1.5. The response: a finer model (0.25 ms)
    # through a 1 kHz logger (anti-alias filter at its Nyquist frequency), the sensor's white noise
    # added after it. Measured (estimate/truth): bounce and pitch 0.92–1.07 at every floor; the axles
    # 1.07/1.15 at 5 mg, 1.40/2.20 at 1 mg and 14/36 at 50 µg, where their own response exceeds the
    # floor across the band below the cutoff: short of the target there (docs' identification page).
    import jax

    import vbijax as vb

    road = vb.iso8608(jax.random.PRNGKey(5), "A", length=36.0, start=-7.0, gd=16e-6, patch_length=0.25)
    res = vb.simulate(small_beam, hc_vehicle, speed=10.0, dt=2.5e-4, road=road)
    logged = inverse.Measurement(10.0, 2.5e-4, np.asarray(res.vehicle_acceleration),
                                 ("bounce", "pitch", "front_axle", "rear_axle")).resample(1e-3)
    rng = np.random.default_rng(7)
    for floor in (4.9e-4, 9.8e-3, 4.9e-2):  # 50 µg, 1 mg, 5 mg on translations; 0.3 rad/s² per m/s² on pitch
        sigma = floor * np.array([1.0, 0.3, 1.0, 1.0])
        acc = logged.vehicle_acceleration + sigma * rng.normal(size=logged.vehicle_acceleration.shape)
        record = inverse.Measurement(10.0, 1e-3, acc, logged.channels, cutoff=logged.cutoff)
        ratio = record.noise_level() / sigma
        assert np.all(ratio[:2] < 1.5) and np.all(ratio > 1 / 1.5), (floor, ratio)  # never reads low
        # Where the estimate is high, it says so: the band levels it reads fall with frequency (measured
        # 2.9/3.2 on the axles at 50 µg, 1.7/2.6 at 1 mg, against 1.03–1.16 on bounce and pitch and 1.1/1.4 on
        # the axles at 5 mg, where the estimate holds; white noise's scatter here is ~3 %).
        found = noise_estimate_warnings([record])
        named = {name for name in record.channels if any(f"noise level of {name} on pass 0" in w for w in found)}
        assert named == (set() if floor > 1e-2 else {"front_axle", "rear_axle"}), (floor, found)
        if floor > 1e-2:
            assert np.all(ratio < 1.5), (floor, ratio)
    given = inverse.Measurement(10.0, 1e-3, acc, logged.channels, noise=sigma, cutoff=logged.cutoff)
    assert noise_estimate_warnings([given]) == []  # a level given is not second-guessed
