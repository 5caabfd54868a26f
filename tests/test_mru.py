"""The MRU model (helideck.sea.mru): noise, bias, latency, rate, dropouts, freezes, determinism.

Tolerances come from sampling statistics: the standard error of a standard deviation estimated from N
independent samples is sigma / sqrt(2 N) (0.22 % at N = 1e5), of a burst fraction about
sqrt(f (1 - f) 2 L / N) for bursts of mean length L.
"""

import math

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.sea.mru import (
    HEAVE,
    PITCH,
    ROLL,
    YAW,
    MRUSpec,
    SampleStatus,
    burst_mask,
    heave_sigma_m,
    sample,
)

N_MRU = 100_000  # samples at 50 Hz: 2000 s


def _still(duration_s=N_MRU / 50.0, dt=0.004, channels=3):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    return t, np.zeros((t.size, channels))


def _broadband(t, seed, f_lo=0.05, f_hi=4.0, n=150):
    """Sum of random-phase sines: a broadband test signal with a sharp autocorrelation peak."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(f_lo, f_hi, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.sin(2 * np.pi * f[None, :] * t[:, None] + ph[None, :]).sum(axis=1) / math.sqrt(n / 2)


def test_defaults_are_the_stated_class_figures():
    s = MRUSpec(seed=0)
    assert s.rate_hz == 50.0
    assert s.roll_noise_rad == pytest.approx(math.radians(0.02))
    assert s.pitch_noise_rad == pytest.approx(math.radians(0.02))
    assert (s.heave_noise_m, s.heave_noise_frac) == (0.05, 0.05)
    assert s.latency_s == 0.005
    assert s.period_s == 0.02


def test_seed_is_required():
    with pytest.raises(TypeError):
        MRUSpec()  # type: ignore[call-arg]


def test_measured_noise_matches_the_spec_on_still_water():
    """1e5 samples of zero motion: the measured std of roll, pitch and heave within 1.5 % (~7 standard
    errors) of the spec; the heave sits on its 5 cm floor."""
    t, x = _still()
    out = sample(MRUSpec(seed=1), t, x)
    assert len(out) >= N_MRU
    std = out.values.std(axis=0)
    assert out.heave_sigma_m == 0.05
    np.testing.assert_allclose(std, [math.radians(0.02), math.radians(0.02), 0.05], rtol=0.015)
    # and the noise is white: lag-1 autocorrelation ~ 0 (standard error 1 / sqrt(N) = 0.003)
    r = out.values[:, ROLL]
    assert abs(np.corrcoef(r[:-1], r[1:])[0, 1]) < 0.015


def test_heave_noise_is_five_percent_of_a_large_heave():
    """A 2 m-amplitude sine heave: significant amplitude 2 std = 2.83 m, 5 % = 0.141 m > 5 cm."""
    dt = 0.002
    t = np.arange(0.0, 2001.0, dt)
    h = 2.0 * np.sin(2 * np.pi * 0.1 * t)
    x = np.column_stack([np.zeros_like(t), np.zeros_like(t), h])
    spec = MRUSpec(seed=2, latency_s=0.0)
    out = sample(spec, t, x)
    expected = 0.05 * 2.0 * float(np.std(h))
    assert out.heave_sigma_m == pytest.approx(expected)
    assert out.heave_sigma_m == pytest.approx(0.05 * 2.0 * 2.0 / math.sqrt(2), rel=1e-3)
    resid = out.values[:, HEAVE] - np.interp(out.t_s, t, h)
    assert resid.std() == pytest.approx(expected, rel=0.015)
    # an explicit amplitude overrides the record's
    assert sample(spec, t, x, heave_amplitude_m=0.5).heave_sigma_m == 0.05
    assert heave_sigma_m(spec, 10.0) == pytest.approx(0.5)


def test_biases_shift_the_mean():
    t, x = _still(channels=4)
    spec = MRUSpec(seed=3, roll_bias_rad=0.01, pitch_bias_rad=-0.02, heave_bias_m=0.3, yaw_bias_rad=0.05,
                   yaw_noise_rad=0.001)
    out = sample(spec, t, x)
    mean = out.values.mean(axis=0)
    se = np.array([spec.roll_noise_rad, spec.pitch_noise_rad, 0.05, 0.001]) / math.sqrt(len(out))
    assert np.all(np.abs(mean - [0.01, -0.02, 0.3, 0.05]) < 5 * se)


def test_latency_is_recovered_by_cross_correlation():
    """A broadband roll at 1 kHz, MRU at 50 Hz with 37 ms latency and its noise: the lag that maximises
    the correlation of the MRU samples with the true signal shifted by tau, searched on a 0.25 ms grid,
    is 37 ms within 0.5 ms (sub-sample: the MRU period is 20 ms)."""
    dt = 0.001
    t = np.arange(0.0, 400.0, dt)
    roll = 0.05 * _broadband(t, seed=7)
    x = np.column_stack([roll, np.zeros_like(t), np.zeros_like(t)])
    out = sample(MRUSpec(seed=4, latency_s=0.037), t, x)
    taus = np.arange(0.0, 0.1, 0.00025)
    y = out.values[:, ROLL]
    sel = out.t_s > 0.2  # every candidate shift stays inside the record
    corr = [np.corrcoef(y[sel], np.interp(out.t_s[sel] - tau, t, roll))[0, 1] for tau in taus]
    tau_hat = taus[int(np.argmax(corr))]
    assert tau_hat == pytest.approx(0.037, abs=0.0005)
    assert max(corr) > 0.99


def test_sample_grid_stamps_and_noise_free_interpolation():
    """Noise off: every sample is the true motion at t_k - latency, exactly for linear motion."""
    t = np.linspace(0.0, 10.0, 2001)
    x = np.column_stack([0.01 * t, -0.02 * t, 0.3 * t - 1.0, 0.001 * t, 2.0 + 0 * t])  # yaw, one extra channel
    spec = MRUSpec(seed=5, rate_hz=20.0, latency_s=0.013, roll_noise_rad=0, pitch_noise_rad=0,
                   heave_noise_m=0, heave_noise_frac=0)
    out = sample(spec, t, x)
    k = np.round(out.t_s * 20.0)
    np.testing.assert_allclose(out.t_s, k / 20.0, atol=1e-12)
    assert out.t_s[0] >= 0.013 and out.t_s[-1] <= 10.013 + 1e-12
    np.testing.assert_allclose(out.stamp_s, out.t_s - 0.013, atol=1e-12)
    te = out.t_s - 0.013
    np.testing.assert_allclose(out.values, np.column_stack([0.01 * te, -0.02 * te, 0.3 * te - 1.0, 0.001 * te,
                                                            2.0 + 0 * te]), atol=1e-12)
    assert out.values.shape == (len(out), 5)
    assert np.all(out.valid) and np.all(out.status == SampleStatus.OK)


def test_yaw_is_unwrapped_for_interpolation_and_wrapped_on_output():
    t = np.linspace(0.0, 4.0, 4001)
    yaw_cont = math.pi - 0.2 + 0.1 * t  # crosses +pi at t = 2 s
    wrapped = np.pi - np.mod(np.pi - yaw_cont, 2 * np.pi)
    x = np.column_stack([0 * t, 0 * t, 0 * t, wrapped])
    spec = MRUSpec(seed=6, latency_s=0.0, roll_noise_rad=0, pitch_noise_rad=0, heave_noise_m=0, heave_noise_frac=0)
    out = sample(spec, t, x)
    exp = np.pi - np.mod(np.pi - (math.pi - 0.2 + 0.1 * out.t_s), 2 * np.pi)
    np.testing.assert_allclose(out.values[:, YAW], exp, atol=1e-12)
    assert np.all(out.values[:, YAW] <= np.pi) and np.all(out.values[:, YAW] > -np.pi)


def test_quantisation_to_the_wire_resolution():
    t, x = _still(duration_s=100.0)
    lsb = math.radians(0.01)
    out = sample(MRUSpec(seed=7, angle_lsb_rad=lsb, heave_lsb_m=0.01), t, x)
    for j, q in ((ROLL, lsb), (PITCH, lsb), (HEAVE, 0.01)):
        c = out.values[:, j] / q
        np.testing.assert_allclose(c, np.round(c), atol=1e-9)


def test_dropout_fraction_and_burst_length_match():
    """10 % loss in bursts of mean 5 samples: over 1e5 samples the fraction within 0.01 (~3.3 standard
    errors, sqrt(0.09 * 10 / 1e5) = 0.003) and the mean burst length within 10 %."""
    t, x = _still()
    out = sample(MRUSpec(seed=8, dropout_prob=0.10, dropout_mean_len=5.0), t, x)
    assert out.dropout_fraction == pytest.approx(0.10, abs=0.01)
    d = out.status == SampleStatus.DROPOUT
    starts = np.flatnonzero(d[1:] & ~d[:-1]).size + int(d[0])
    assert d.sum() / starts == pytest.approx(5.0, rel=0.10)
    assert np.array_equal(out.valid, ~d)
    assert np.all(np.isnan(out.values[d])) and np.all(np.isnan(out.stamp_s[d]))
    assert np.all(np.isfinite(out.values[~d]))


@pytest.mark.parametrize("frac,mean_len", [(0.02, 1.0), (0.3, 3.0), (0.5, 1.0), (0.75, 3.0)])
def test_burst_mask_statistics(frac, mean_len):
    """Including the upper limits L / (L + 1) (0.5 for L = 1: strictly alternating)."""
    rng = np.random.default_rng(9)
    m = burst_mask(rng, 200_000, frac, mean_len)
    assert m.shape == (200_000,) and m.dtype == bool
    assert m.mean() == pytest.approx(frac, abs=0.01)
    starts = np.flatnonzero(m[1:] & ~m[:-1]).size + int(m[0])
    assert m.sum() / starts == pytest.approx(mean_len, rel=0.05)
    assert not burst_mask(rng, 100, 0.0, 4.0).any()


def test_frozen_samples_repeat_value_and_stamp():
    """Fault A2: frozen samples are delivered, repeat the last fresh value and its (non-advancing)
    sensor timestamp, while the emission time advances."""
    t, x = _still(duration_s=400.0)
    x[:, ROLL] = 0.1 * np.sin(t)
    out = sample(MRUSpec(seed=10, freeze_prob=0.1, freeze_mean_len=4.0), t, x)
    fz = out.status == SampleStatus.FROZEN
    assert 0.08 < out.frozen_fraction < 0.12
    assert np.all(out.valid[fz])
    assert np.all(np.diff(out.t_s) > 0)
    idx = np.flatnonzero(fz)
    prev = idx - 1
    np.testing.assert_array_equal(out.values[idx], out.values[prev])
    np.testing.assert_array_equal(out.stamp_s[idx], out.stamp_s[prev])
    assert np.all(np.diff(out.stamp_s[~fz]) > 0)  # fresh stamps advance
    assert not fz[0]


def test_dropout_wins_over_freeze():
    t, x = _still(duration_s=400.0)
    out = sample(MRUSpec(seed=11, freeze_prob=0.3, freeze_mean_len=3.0, dropout_prob=0.3, dropout_mean_len=3.0),
                 t, x)
    d = out.status == SampleStatus.DROPOUT
    assert np.array_equal(~out.valid, d)
    assert out.frozen_fraction == pytest.approx(0.3 * 0.7, abs=0.02)


def test_same_seed_same_output_and_another_seed_differs():
    t, x = _still(duration_s=200.0, channels=4)
    spec = MRUSpec(seed=12, dropout_prob=0.05, dropout_mean_len=2.0, freeze_prob=0.05)
    a, b = sample(spec, t, x), sample(spec, t, x)
    for f in ("t_s", "stamp_s", "values", "valid", "status"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    c = sample(MRUSpec(seed=13, dropout_prob=0.05, dropout_mean_len=2.0, freeze_prob=0.05), t, x)
    assert not np.array_equal(np.nan_to_num(a.values), np.nan_to_num(c.values))
    # the noise of the first three channels does not depend on how many channels there are
    d = sample(spec, t, x[:, :3])
    np.testing.assert_array_equal(a.values[:, :3], d.values)


@pytest.mark.parametrize("kw,name", [
    ({"rate_hz": 0.0}, "rate_hz"),
    ({"latency_s": -0.001}, "latency_s"),
    ({"roll_noise_rad": -1.0}, "roll_noise_rad"),
    ({"heave_bias_m": math.nan}, "heave_bias_m"),
    ({"dropout_prob": 0.6}, "dropout_prob"),  # > 1/2 impossible with bursts of mean 1
    ({"dropout_prob": -0.1}, "dropout_prob"),
    ({"dropout_mean_len": 0.5}, "dropout_mean_len"),
    ({"freeze_prob": 0.9, "freeze_mean_len": 3.0}, "freeze_prob"),  # limit 0.75
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
])
def test_spec_validation(kw, name):
    args = {"seed": 0, **kw}
    with pytest.raises(ParameterError) as e:
        MRUSpec(**args)
    assert e.value.name == name


def test_input_validation():
    spec = MRUSpec(seed=0)
    t = np.linspace(0, 1, 11)
    with pytest.raises(ParameterError, match="motion_true"):
        sample(spec, t, np.zeros((11, 2)))
    with pytest.raises(ParameterError, match="motion_true"):
        sample(spec, t, np.zeros((10, 3)))
    bad = np.zeros((11, 3))
    bad[4, 1] = np.nan
    with pytest.raises(ParameterError, match="row 4, column 1"):
        sample(spec, t, bad)
    with pytest.raises(ParameterError, match="strictly increasing"):
        sample(spec, t[::-1], np.zeros((11, 3)))
    with pytest.raises(ParameterError, match="t_true"):
        sample(spec, np.array([0.0, 0.001]) + 0.0001, np.zeros((2, 3)))  # shorter than one period
    with pytest.raises(ParameterError, match="heave_amplitude_m"):
        sample(spec, t, np.zeros((11, 3)), heave_amplitude_m=-1.0)


def test_coloured_heave_error_is_stationary_from_the_first_sample():
    """The 0.2 Hz coloured heave error (the default scenario's MRU) over 200 seeds of still water: its
    spread over the first 2 s equals its spread over 30-32 s (the steady state) within 20 % (the
    standard error of a std over ~200 x 0.8 independent values is ~6 %), and no seed starts beyond 5
    sigma. Before the fix the zero-phase filter's short odd padding turned the first white value into
    a start-up transient: a median worst error of 9.4 sigma in the first second (issue 15, A15 review)."""
    t, x = _still(duration_s=40.0)
    first, steady, worst = [], [], []
    for seed in range(1000, 1200):
        out = sample(MRUSpec(seed=seed, heave_noise_bandwidth_hz=0.2, latency_s=0.0), t, x, heave_amplitude_m=2.0)
        e = out.values[:, HEAVE] / out.heave_sigma_m
        first.append(e[out.t_s < 2.0])
        steady.append(e[(out.t_s >= 30.0) & (out.t_s < 32.0)])
        worst.append(np.abs(e[out.t_s < 1.0]).max())
    s0, s1 = np.concatenate(first).std(), np.concatenate(steady).std()
    assert s0 == pytest.approx(s1, rel=0.2), (s0, s1)
    assert max(worst) < 5.0, (np.median(worst), max(worst))
