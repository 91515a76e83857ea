from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from cueing.filters import FilterBank, discretize, second_order_highpass, sos_freqresp, sosfilt_causal
from cueing.indicators import channel_scores, classify, comparison_percent
from cueing.motion import VehicleMotion, combined_sequence, thesis_motion_1, thesis_motion_2, transfer_to_head
from cueing.simulator import head_motion
from cueing.vestibular import canal_tf, margin_warnings, otolith_tf
from yterm_gen.cueing_config import bundled_names, load_vestibular

YM = otolith_tf(0.4, 13.2, 5.33, 0.66)
ROLL = canal_tf(1.0, 6.1, 0.1, 30.0)


@pytest.mark.parametrize(("w", "mag"), [(0.01, 0.403), (0.1, 0.583), (0.5, 0.891), (1, 0.815), (2, 0.596),
                                        (5, 0.287), (10, 0.148)])
def test_young_meiry_otolith_bode_points(w: float, mag: float) -> None:
    assert abs(YM.freqresp(np.array([w]))[0]) == pytest.approx(mag, abs=1.5e-3)


@pytest.mark.parametrize(("w", "mag"), [(0.05, 0.243), (0.1, 0.494), (0.5, 0.947), (1, 0.981), (5, 0.894),
                                        (10, 0.707)])
def test_roll_canal_bode_points(w: float, mag: float) -> None:
    assert abs(ROLL.freqresp(np.array([w]))[0]) == pytest.approx(mag, abs=1.5e-3)


def test_pitch_and_yaw_canals_and_poles() -> None:
    assert abs(canal_tf(1.0, 5.3, 0.1, 30.0).freqresp(np.array([0.1]))[0]) == pytest.approx(0.444, abs=1.5e-3)
    assert abs(canal_tf(1.0, 10.2, 0.1, 30.0).freqresp(np.array([0.1]))[0]) == pytest.approx(0.677, abs=1.5e-3)
    np.testing.assert_allclose(sorted(ROLL.poles.real), sorted([-1 / 6.1, -10.0, -1 / 30.0]))
    np.testing.assert_allclose(ROLL.zeros, [0.0, 0.0])
    np.testing.assert_allclose(sorted(YM.poles.real), sorted([-1 / 5.33, -1 / 0.66]))
    np.testing.assert_allclose(YM.zeros, [-1 / 13.2])
    assert YM.dc_gain() == pytest.approx(0.4)
    lead = canal_tf(2.0, 6.1, 0.1, 30.0, 0.05)
    np.testing.assert_allclose(sorted(lead.zeros.real), [-20.0, 0.0, 0.0])


def test_discrete_matches_continuous_below_a_tenth_of_nyquist() -> None:
    dt = 0.01
    w = np.logspace(-2, np.log10(0.1 * np.pi / dt), 60)
    for tf in (YM, ROLL, second_order_highpass(2.5, 1.0)):
        hc = tf.freqresp(w)
        hd = sos_freqresp(discretize(tf, dt), w, dt)
        np.testing.assert_allclose(np.abs(hd), np.abs(hc), rtol=0.01, atol=1e-4)


def test_prewarp_is_exact_at_its_frequency() -> None:
    dt = 0.02
    tf = second_order_highpass(8.0, 0.7)
    w0 = np.array([20.0])
    exact = sos_freqresp(discretize(tf, dt, prewarp_rad_s=20.0), w0, dt)
    np.testing.assert_allclose(exact, tf.freqresp(w0), rtol=1e-9)


def test_filters_are_causal_and_stepping_matches_sosfilt() -> None:
    sos = discretize(YM, 0.01)
    x = np.zeros(400)
    x[200] = 1.0
    y = sosfilt_causal(sos, x)
    assert np.all(y[:200] == 0.0)
    assert abs(y[200]) > 0
    st = FilterBank([sos])
    rng = np.random.default_rng(0)
    u = rng.normal(size=500)
    np.testing.assert_allclose([st.step([v])[0] for v in u], signal.sosfilt(sos, u), atol=1e-12)


def test_filter_bank_steps_filters_of_any_size_each_on_its_own_input() -> None:
    # One and two sections, side by side: each output is its own filter of its own input.
    bank_sos = [discretize(second_order_highpass(2.0, 0.7), 0.01), discretize(YM, 0.01),
                np.vstack([discretize(YM, 0.01), discretize(second_order_highpass(5.0, 1.0), 0.01)])]
    assert [s.shape[0] for s in bank_sos] == [1, 1, 2]
    bank = FilterBank(bank_sos)
    u = np.random.default_rng(1).normal(size=(300, 3))
    out = np.array([bank.step(list(row)) for row in u])
    for i, sos in enumerate(bank_sos):
        np.testing.assert_allclose(out[:, i], signal.sosfilt(sos, u[:, i]), atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        FilterBank([np.array([[np.nan, 0.0, 0.0, 1.0, 0.0, 0.0]])])


def test_static_roll_presents_lateral_specific_force() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    att = np.tile([np.radians(10.0), 0.0, 0.0], (t.size, 1))
    f, w = head_motion(t, att, np.zeros((t.size, 3)), np.array([0.0, 0.0, 0.85]))
    np.testing.assert_allclose(f[:, 1], 1.703, atol=1e-3)
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
    att = np.tile([0.0, np.radians(-10.0), 0.0], (t.size, 1))  # nose-up
    f, _ = head_motion(t, att, np.zeros((t.size, 3)), np.zeros(3))
    np.testing.assert_allclose(f[:, 0], 1.703, atol=1e-3)


def test_tilting_about_a_point_below_the_head_adds_tangential_acceleration() -> None:
    t = np.arange(0.0, 2.0, 0.001)
    alpha = 0.2  # rad/s^2 roll acceleration
    att = np.column_stack([0.5 * alpha * t**2, 0 * t, 0 * t])
    f, _ = head_motion(t, att, np.zeros((t.size, 3)), np.array([0.0, 0.0, 0.85]))
    k = 100
    # Head 0.85 m above the centre: alpha x r = (0, -0.85 alpha, 0) in base axes at small angles.
    expected_y = -0.85 * alpha + 9.81 * np.sin(att[k, 0])
    assert f[k, 1] == pytest.approx(expected_y, abs=2e-3)


def test_head_transfer_of_a_constant_rotation() -> None:
    t = np.arange(0.0, 3.0, 0.01)
    w = np.tile([0.1, -0.2, 0.5], (t.size, 1))
    f = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    r = np.array([0.5, 0.3, 0.8])
    head = transfer_to_head(VehicleMotion(t, f, w), r)
    np.testing.assert_allclose(head.specific_force - f, np.tile(np.cross(w[0], np.cross(w[0], r)), (t.size, 1)),
                               atol=1e-12)


def test_thesis_motion_breakpoints() -> None:
    m1 = thesis_motion_1()
    def at(m: VehicleMotion, t: float, k: int) -> float:
        return float(m.specific_force[round(t / 0.01), k])
    assert at(m1, 0.0, 0) == 5.0 and at(m1, 5.0, 0) == 5.0
    assert at(m1, 11.0, 0) == pytest.approx(5.0 - 4.0 * 6.0 / 9.0)  # 2.33, linear 5 -> 1 over 5-14 s
    assert at(m1, 14.0, 0) == pytest.approx(1.0) and at(m1, 15.0, 0) == 0.0
    assert at(m1, 11.0, 1) == 0.0 and at(m1, 14.0, 1) == 4.0 and at(m1, 15.0, 1) == 4.0 and at(m1, 16.0, 1) == 0.0
    m2 = thesis_motion_2()
    assert at(m2, 1.5, 0) == -10.0 and at(m2, 2.5, 0) == -10.0 and at(m2, 3.0, 0) == pytest.approx(-8.0)
    assert at(m2, 6.0, 0) == 2.5 and at(m2, 10.49, 0) == 2.5 and at(m2, 10.5, 0) == 0.0
    assert at(m2, 3.0, 1) == -10.0 and at(m2, 6.0, 1) == -6.0 and at(m2, 10.5, 1) == 0.0
    np.testing.assert_allclose(m1.specific_force[:, 2], 9.81)
    c = combined_sequence()
    assert c.duration_s == pytest.approx(32.0)
    np.testing.assert_allclose(c.specific_force[1700:], m2.specific_force[: c.time_s.size - 1700])
    np.testing.assert_allclose(c.specific_force[1601:1700, :2], 0.0)


def test_indicators_of_a_sine_error_over_whole_periods() -> None:
    dt, A, n = 0.001, 3.0, 5
    t = np.arange(0.0, n * 2.0, dt)  # 0.5 Hz, 10 s
    ref = A * np.sin(np.pi * t)
    sc = channel_scores(ref, np.zeros_like(ref), dt, 0.0, thesis=True)
    D = t.size * dt
    assert sum(sc.mag.values()) == pytest.approx(2 * A * D / np.pi, rel=1e-3)
    assert sum(sc.var.values()) == pytest.approx(4 * A * n, rel=1e-3)
    assert sc.mag2["scaled"] == pytest.approx(A * np.sqrt(D / 2), rel=1e-3)


def test_opposite_constant_responses_are_a_false_cue() -> None:
    dt = 0.01
    ref = np.full(100, 2.0)
    sim = np.full(100, -1.0)
    sc = channel_scores(ref, sim, dt, 0.0)
    assert sc.mag["false"] == pytest.approx(3.0)
    assert sc.var["false"] == 0.0 and sc.mag["scaled"] == 0.0
    assert sc.time_s["false"] == pytest.approx(1.0)


def test_within_margin_counts_nothing_and_sign_symmetry() -> None:
    rng = np.random.default_rng(1)
    ref = rng.normal(size=500)
    sim = ref + rng.uniform(-0.5, 0.5, 500)
    sc = channel_scores(ref, sim, 0.01, 0.5)
    assert all(v == 0.0 for v in (*sc.mag.values(), *sc.var.values()))
    sim2 = rng.normal(size=500)
    a = channel_scores(ref, sim2, 0.01, 0.3)
    b = channel_scores(-ref, -sim2, 0.01, 0.3)
    assert a.mag == b.mag and a.var == b.var


def test_missing_cue_and_delay() -> None:
    ref = np.concatenate([np.zeros(50), np.full(50, 5.0)])
    sim = np.zeros(100)
    assert set(classify(ref, sim, 1.0)[50:]) == {"missing"}
    assert set(classify(ref, sim, 1.0, thesis=True)[50:]) == {"scaled"}
    t = np.arange(0, 20, 0.01)
    s = np.sin(t) * np.exp(-0.05 * t)
    delayed = np.interp(t - 0.3, t, s, left=0.0)
    assert channel_scores(s, delayed, 0.01, 0.0).delay_s == pytest.approx(0.3, abs=0.011)
    assert comparison_percent(200.0, 150.0) == pytest.approx(25.0)
    # An undefined ratio is nan (null in JSON, "n/a" printed), both-zero included; no -0.0.
    assert math.isnan(comparison_percent(0.0, 0.0)) and math.isnan(comparison_percent(0.0, 3.0))
    same = comparison_percent(-2.0, -2.0)
    assert same == 0.0 and not math.copysign(1.0, same) < 0
    from yterm_gen.tables import no_negative_zero

    assert no_negative_zero("-0.0 %") == "0.0 %" and no_negative_zero("-0.00") == "0.00"
    assert no_negative_zero("-0.1") == "-0.1" and no_negative_zero("+0.0 %") == "+0.0 %"


def test_bundled_vestibular_sets_load_and_margin_check() -> None:
    names = bundled_names("vestibular")
    assert {"afferent-ym", "young-meiry", "telban-cardullo"} <= set(names)
    m = load_vestibular("afferent-ym")
    oto, _ = m.band_gains()
    np.testing.assert_allclose(oto, 6.0, rtol=1e-3)
    warnings = margin_warnings(m, m.margin_otolith, m.margin_canal)
    assert len(warnings) == 1 and "canal margin 4.001" in warnings[0]
    do, dc = m.derived_margins()
    assert not margin_warnings(m, float(do[:2].mean()), float(dc[:2].mean()))
    ym = load_vestibular("young-meiry")
    assert not margin_warnings(ym, ym.margin_otolith, ym.margin_canal)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_butterworth_filtfilt_matches_scipy(order: int) -> None:
    from scipy.signal import butter, sosfiltfilt

    from cueing.filters import butterworth_lowpass, discretize, filtfilt

    fs, fc = 1000.0, 5.0
    sos = discretize(butterworth_lowpass(order, 2 * np.pi * fc), 1 / fs, prewarp_rad_s=2 * np.pi * fc)
    x = np.cumsum(np.random.default_rng(order).normal(size=(3000, 2)), axis=0) + 3.0
    ref = sosfiltfilt(butter(order, fc, fs=fs, output="sos"), x, axis=0)
    assert np.abs(filtfilt(sos, x) - ref).max() < 1e-9 * np.abs(ref).max()
    # A constant passes unchanged; too short a signal is refused.
    assert np.allclose(filtfilt(sos, np.full(100, 2.5)), 2.5)
    with pytest.raises(ValueError):
        filtfilt(sos, np.zeros(5))
