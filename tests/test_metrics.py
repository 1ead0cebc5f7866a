"""The comparison's metric functions against hand-computed values on
synthetic signals (closed forms)."""

import math

import numpy as np
import pytest

from kinteach_drake import execute, record

DT = 0.001  # s


def _t(duration):
    return np.arange(0.0, duration, DT)


def _bouncing_contact(t):
    """Contact force (N): an impact at 1.0 s with a bounce (back in contact
    40 ms later), a press from 1.1 to 3.0 s, a second touch-down at 4.0 s."""
    f = np.zeros_like(t)
    f[(t >= 1.0 - 1e-9) & (t < 1.02)] = 80.0
    f[(t >= 1.06 - 1e-9) & (t < 1.07)] = 20.0
    f[(t >= 1.1 - 1e-9) & (t < 3.0)] = 10.0
    f[t >= 4.0 - 1e-9] = 12.0
    return f


def test_touchdowns_merge_bounces_and_split_after_a_gap():
    t = _t(5.0)
    f = _bouncing_contact(t)
    onsets = execute.detect_touchdowns(t, f, min_gap=0.5)
    np.testing.assert_allclose(t[onsets], [1.0, 4.0], atol=1e-9)
    every = execute.detect_touchdowns(t, f, min_gap=0.0)
    np.testing.assert_allclose(t[every], [1.0, 1.06, 1.1, 4.0], atol=1e-9)
    # Vectors give the same as their magnitudes; forces at or below the
    # threshold are no contact.
    direction = np.array([0.6, 0.0, 0.8])
    np.testing.assert_array_equal(
        execute.detect_touchdowns(t, f[:, None] * direction), onsets)
    np.testing.assert_allclose(
        t[execute.detect_touchdowns(t, f, threshold=11.0, min_gap=0.0)],
        [1.0, 1.06, 4.0], atol=1e-9)
    np.testing.assert_allclose(
        t[execute.detect_touchdowns(t, f, threshold=15.0)], [1.0], atol=1e-9)
    assert execute.detect_touchdowns(t, np.zeros_like(t)).size == 0


def test_peak_force_of_a_known_pulse():
    t = _t(2.0)
    # A 20 ms half-sine impact of 50 N at 1.0 s, then a 10 N press.
    pulse = np.where((t >= 1.0) & (t <= 1.02),
                     50.0 * np.sin(math.pi * (t - 1.0) / 0.02), 0.0)
    press = np.where(t >= 1.1, 10.0, 0.0)
    force = np.stack([np.zeros_like(t), 0.3 * press, pulse + press], axis=1)
    peaks = execute.peak_forces(t, force, [1.0], window=(0.0, 0.5))
    np.testing.assert_allclose(peaks, [50.0], rtol=1e-9)
    # After the impact only the press is left: |(0, 3, 10)| N.
    later = execute.peak_forces(t, force, [1.0], window=(0.2, 0.5))
    np.testing.assert_allclose(later, [math.hypot(3.0, 10.0)], rtol=1e-12)
    assert np.isnan(execute.peak_forces(t, force, [5.0])[0])


def test_causal_low_pass_has_unit_dc_gain_and_minus_3_db_at_the_cutoff():
    t = _t(4.0)
    cutoff = 20.0
    step = record.low_pass(np.where(t >= 0.5, 7.0, 0.0), 1 / DT, cutoff,
                           causal=True)
    assert step[t > 1.0].min() == pytest.approx(7.0, abs=1e-6)
    sine = record.low_pass(np.sin(2 * math.pi * cutoff * t), 1 / DT, cutoff,
                           causal=True)
    steady = sine[t > 2.0]
    assert steady.max() == pytest.approx(1 / math.sqrt(2), rel=1e-3)
    # A short impact is smoothed: the 20 ms half-sine loses much of its
    # peak, and the filter is causal (nothing before the pulse).
    pulse = np.where((t >= 1.0) & (t <= 1.02),
                     100.0 * np.sin(math.pi * (t - 1.0) / 0.02), 0.0)
    filtered = record.low_pass(pulse, 1 / DT, cutoff, causal=True)
    assert np.all(filtered[t < 1.0] == 0.0)
    assert 20.0 < filtered.max() < 90.0


def test_energy_of_a_constant_braking_force():
    # The arm moves down at 0.5 m/s for 2 s; the person brakes with 20 N
    # (up) during the first second and pushes along (down) in the second:
    # only the braking counts, 20 N × 0.5 m/s × 1 s = 10 J.
    t = np.linspace(0.0, 2.0, 2001)
    v = np.tile([0.0, 0.0, -0.5], (t.size, 1))
    force = np.where((t <= 1.0)[:, None], [0.0, 0.0, 20.0],
                     [0.0, 0.0, -20.0])
    assert execute.extracted_energy(t, v, force) == pytest.approx(
        10.0, abs=0.01)
    assert execute.extracted_energy(t, v, -np.abs(force)) == 0.0


@pytest.mark.parametrize("phi", [0.3, math.pi / 2, 2.5])
def test_energy_of_a_sinusoidal_pair(phi):
    """v = A sin ωt, F = B sin(ωt + φ) along one axis: the power is
    (AB/2)(cos φ − cos(2ωt + φ)), whose negative part integrates to
    (AB/2ω)(sin φ − φ cos φ) per period π/ω."""
    A, B, omega, periods = 0.3, 12.0, 2 * math.pi * 1.5, 6
    t = np.linspace(0.0, periods * math.pi / omega, 20001)
    v = np.zeros((t.size, 3))
    force = np.zeros((t.size, 3))
    v[:, 1] = A * np.sin(omega * t)
    force[:, 1] = B * np.sin(omega * t + phi)
    expected = periods * A * B / (2 * omega) * (math.sin(phi)
                                                - phi * math.cos(phi))
    assert execute.extracted_energy(t, v, force) == pytest.approx(
        expected, rel=1e-4)


def test_touchdown_speeds_and_cycle_times():
    v = np.array([[0.0, 0.1, -0.4], [0.3, 0.0, -0.2], [0.0, 0.0, 0.0]])
    n = np.array([0.0, 0.6, 0.8])
    np.testing.assert_allclose(execute.touchdown_speeds(v, n, [0, 1]),
                               [abs(0.06 - 0.32), 0.16])
    np.testing.assert_allclose(execute.cycle_times([0.0, 10.0, 21.0], 30.0),
                               [10.0, 11.0, 9.0])


@pytest.mark.parametrize("call, name", [
    (lambda: execute.detect_touchdowns([0.0, 0.0, 1.0], [0, 1, 2]), "t"),
    (lambda: execute.detect_touchdowns([0.0, 1.0], [0, 1, 2]), "force"),
    (lambda: execute.detect_touchdowns([0.0, 1.0], [0, np.nan]), "force"),
    (lambda: execute.detect_touchdowns([0.0, 1.0], [0, 1], threshold=-1),
     "threshold"),
    (lambda: execute.detect_touchdowns([0.0, 1.0], [0, 1], min_gap=-1),
     "min_gap"),
    (lambda: execute.peak_forces([0.0, 1.0], [0, 1], [0.0],
                                 window=(0.5, 0.1)), "window"),
    (lambda: record.low_pass(np.zeros(1000), 1 / DT, 600.0, causal=True),
     "cutoff_hz"),
    (lambda: record.low_pass(np.zeros(3), -1.0, 1.0, causal=True), "rate_hz"),
    (lambda: execute.extracted_energy([0.0, 1.0], np.zeros((2, 2)),
                                      np.zeros((2, 3))), "v"),
    (lambda: execute.touchdown_speeds(np.zeros((2, 3)), [0, 0, 2], [0]),
     "normal"),
    (lambda: execute.touchdown_speeds(np.zeros((2, 3)), [0, 0, 1], [2]),
     "indices"),
    (lambda: execute.cycle_times([1.0, 0.5], 2.0), "starts"),
    (lambda: execute.cycle_times([0.0, 1.0], 1.0), "end"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        call()
