"""The controller under faults and noise: measurement noise and
quantization, NaN/inf input, kinematic singularities, the TCP starting
below the surface, a surface that moves, torque-rate limiting.

Stated bounds (checked here):
  * with the FR3's measurement levels (q quantized to 2e-5 rad, q̇ noise
    σ = 1e-3 rad/s; our assumption of the real interface) and at 10× the
    noise, f_IMP never steps by more than 0.5 N × (noise / FR3 level)
    between two 1 ms samples with the paper's law, and by more than
    1 N × (noise / FR3 level) with the default law (1 N per ms at the TCP
    is, over the arm's lever of ≤ 1 m, a joint-torque step within the
    FR3's 1000 N·m/s torque-rate limit): d* does toggle on and
    off near ζ̇ = v_ths, but its value goes to zero there continuously, so
    the toggling moves the force by amounts proportional to the velocity
    noise; the normal decoupling adds the noise of the modelled damping
    forces it cancels (measured: 0.16 / 1.6 N with the paper's law, 0.64 /
    4.7 N with the default law, at 1× / 10×); the torques stay finite and
    within the effort limits, and the touch-down speed stays within
    3·|v_ths| at the FR3's level;
  * a NaN/inf state gives the gravity-plus-damping torque, the fault flag,
    and full recovery; the torque never becomes NaN;
  * near a singularity the torque stays bounded (the damped task inertia);
  * below the surface, or when the surface jumps toward the TCP, d* ≤ d_max
    and (with the 1000 N·m/s rate limit) the torque rate stays within it.
"""

import math

import numpy as np
import pytest
from simulation import simulate_approach

from kinteach_drake import robot, teach
from kinteach_drake.teach import (DIAGNOSTICS, Hyperplane,
                                  ImpactAwareComplianceController,
                                  ImpactAwareParams)

PLANE = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.1])
EFFORT = robot.GetFr3Limits().effort
FAULT = DIAGNOSTICS.index("fault")


def approach(params, *, v0=0.5, start=(0.45, 0.0, 0.35), duration=6.0,
             **diagram):
    return simulate_approach(params, start, -v0 * params.surfaces[0].normal,
                             duration=duration, **diagram)


def exp_a_params(**kwargs):
    return ImpactAwareParams(surfaces=(PLANE,), p_ths=0.2, v_ths=-0.002,
                             translational_stiffness=(1000.0, 1000.0, 0.0),
                             rotational_stiffness=50.0,
                             torque_rate_limit=1000.0, **kwargs)


@pytest.mark.parametrize("paper_law", [False, True])
@pytest.mark.parametrize("noise_scale", [1.0, 10.0])
def test_measurement_noise_and_quantization(noise_scale, paper_law):
    sensor = teach.StateSensor(q_resolution=2e-5,
                               v_noise=1e-3 * noise_scale, seed=4)
    params = (exp_a_params(normal_decoupling=False, hold_reaction=False)
              if paper_law else exp_a_params())
    logs = approach(params, sensor=sensor)
    _, tau = logs["torque"]
    _, f_imp = logs["f_imp"]
    _, d_star = logs["d_star"]
    zeta, zeta_dot = logs["zeta"][1], logs["zeta_dot"][1]
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= EFFORT + 1e-9)
    assert np.max(np.abs(np.diff(f_imp))) <= (
        0.5 if paper_law else 1.0) * noise_scale
    switches = int(np.sum((d_star[1:] > 0) != (d_star[:-1] > 0)))
    print(f"noise ×{noise_scale:g}: d* switched {switches} times, largest "
          f"f_IMP step {np.max(np.abs(np.diff(f_imp))):.3f} N")
    hit = np.flatnonzero(zeta <= 1e-3)
    if noise_scale == 1.0:
        assert hit.size == 0 or abs(zeta_dot[hit[0]]) <= 3 * 0.002


def test_nan_and_inf_state_give_a_safe_torque_and_recovery():
    faults = [(0.30, 0.35), (0.60, 0.601)]
    sensor = teach.StateSensor(faults=faults)
    logs = approach(exp_a_params(), sensor=sensor, duration=1.0)
    t, tau = logs["torque"]
    _, fault = logs["fault"]
    assert np.all(np.isfinite(tau))
    inside = (t > 0.302) & (t < 0.349)
    assert np.all(fault[inside] == 1.0)
    after = t > 0.61
    assert np.all(fault[after] == 0.0)
    # The rate limit holds through the fault and the recovery.
    rate = np.abs(np.diff(tau, axis=0)) / np.diff(t)[:, None]
    assert rate.max() <= 1000.0 * (1 + 1e-9)


def test_inf_input_directly():
    plant = robot.MakeFr3Plant()
    controller = ImpactAwareComplianceController(plant, exp_a_params())
    context = controller.CreateDefaultContext()
    x = np.concatenate([robot.FR3_READY_Q, np.zeros(7)])
    x[3] = math.inf
    controller.get_input_port(0).FixValue(context, x)
    values = controller.EvalUniquePeriodicDiscreteUpdate(context)
    assert np.all(np.isfinite(values.get_vector(0).value()))
    assert values.get_vector(1).value()[FAULT] == 1.0


@pytest.mark.parametrize("q", [
    np.zeros(7),  # the arm stretched straight up: J loses rank
    np.array([0.0, 0.0, 0.0, -0.1518, 0.0, 0.5445, 0.0]),  # at the limits
])
def test_torque_stays_bounded_near_singularities(q):
    plant = robot.MakeFr3Plant()
    controller = ImpactAwareComplianceController(plant, ImpactAwareParams(
        surfaces=(Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.9]),), p_ths=0.2))
    context = controller.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(0.0, 0.5, 7)
        controller.get_input_port(0).FixValue(
            context, np.concatenate([q + 1e-4 * rng.standard_normal(7), v]))
        tau = controller.EvalUniquePeriodicDiscreteUpdate(context) \
            .get_vector(0).value()
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= EFFORT)


def test_starting_below_the_surface_keeps_d_star_bounded():
    # The plane 2 cm above the TCP's start: ζ < 0 from the first sample.
    plane = Hyperplane([0.0, 0.0, 1.0], [0.0, 0.0, 0.37])
    params = ImpactAwareParams(surfaces=(plane,), p_ths=0.2,
                               torque_rate_limit=1000.0, d_max=500.0)
    logs = approach(params, v0=0.3, duration=1.0)
    t, tau = logs["torque"]
    _, d_star = logs["d_star"]
    assert logs["zeta"][1][0] < 0
    assert d_star.max() <= 500.0
    assert np.all(np.abs(tau) <= EFFORT)
    rate = np.abs(np.diff(tau, axis=0)) / np.diff(t)[:, None]
    assert rate.max() <= 1000.0 * (1 + 1e-9)


def test_a_surface_that_jumps_toward_the_tcp():
    params = exp_a_params()
    logs = approach(params, v0=0.3, duration=1.5,
                    surface_motion=lambda t: [0.15 if t >= 0.5 else 0.0])
    t, tau = logs["torque"]
    _, d_star = logs["d_star"]
    zeta = logs["zeta"][1]
    k = np.searchsorted(t, 0.5)
    assert zeta[k + 2] < zeta[k - 2] - 0.1  # the surface really jumped
    assert d_star.max() <= params.d_max
    rate = np.abs(np.diff(tau, axis=0)) / np.diff(t)[:, None]
    assert rate.max() <= 1000.0 * (1 + 1e-9)
    assert np.all(np.abs(tau) <= EFFORT)


def test_rate_limit_tames_the_constant_damping_jump():
    free = approach(ImpactAwareParams(
        method="constant", constant_damping=60.0, surfaces=(PLANE,),
        p_ths=0.2, translational_stiffness=(1000.0, 1000.0, 0.0),
        rotational_stiffness=50.0), v0=0.8, duration=0.5)
    limited = approach(exp_a_params(method="constant",
                                    constant_damping=60.0),
                       v0=0.8, duration=0.5)

    def max_rate(logs):
        t, tau = logs["torque"]
        return (np.abs(np.diff(tau, axis=0)) / np.diff(t)[:, None]).max()

    assert max_rate(free) > 1000.0  # the jump of d* at the region's entry
    assert max_rate(limited) <= 1000.0 * (1 + 1e-9)
