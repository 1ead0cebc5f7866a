"""Contact-transition detection and manual annotation (paper §V-A).

Synthetic recordings have known transitions (force steps and ramps, sensor
noise, an offset, a soft contact); the simulated one is a Drake plant whose
tool tip is pressed onto a table, with the truth taken from Drake's contact
results."""

import dataclasses
import warnings

import numpy as np
import pytest

from kinteach_drake import robot
from kinteach_drake.record import (ContactDetectionOptions, ContactTransition,
                                   Demonstration, add_contact, detect_contacts,
                                   detection_signals, remove_contact)

RATE_HZ = 1000.0
TOLERANCE = 0.010  # s, the issue's ±10 ms


def _profile(t, start, stop, rise, fall):
    """0 → 1 → 0: linear rise over ``rise`` s from ``start``, fall over
    ``fall`` s from ``stop`` (0 s: a step)."""
    up = np.clip((t - start) / rise, 0, 1) if rise > 0 else \
        (t >= start).astype(float)
    down = np.clip((t - stop) / fall, 0, 1) if fall > 0 else \
        (t >= stop).astype(float)
    return up - down


def synthetic(seed, sigma, *, soft=True, soft_force=5.0, duration=9.0):
    """A recording with four sharp contacts (two steps, two ramps) and,
    optionally, a soft one (``soft_force`` N, ramps of 0.5 s); returns
    (demo, [(time, kind)] of the sharp ones, soft interval, contact
    directions)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / RATE_HZ)
    q = robot.FR3_READY_Q + 0.3 * np.sin(2 * np.pi * 0.1 * t)[:, None] * \
        np.array([1, 0.5, 1, 0.5, 1, 0.5, 1])
    force = np.zeros((t.size, 3))
    truth, directions = [], []
    # (start, stop, rise, fall, amplitude N): steps and ramps up to 50 ms.
    sharp = [(0.5, 1.4, 0.0, 0.0, 8.0), (2.0, 3.1, 0.02, 0.05, 12.0),
             (3.6, 4.2, 0.05, 0.0, 6.0), (6.9, 8.0, 0.0, 0.03, 20.0)]
    for start, stop, rise, fall, amplitude in sharp:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        # The operator's pressing varies by ± 20 % at 1 Hz while in contact.
        varying = 1 + 0.2 * np.sin(2 * np.pi * t + rng.uniform(0, 2 * np.pi))
        force += (_profile(t, start, stop, rise, fall) * varying)[:, None] * \
            amplitude * direction
        truth += [(start, "touchdown"), (stop + fall, "liftoff")]
        directions += [direction, direction]
    soft_interval = (4.8, 6.3)
    if soft:  # 5 N over 0.5 s (10 N/s): below every rate threshold
        force += _profile(t, 4.8, 5.8, 0.5, 0.5)[:, None] * \
            np.array([0.0, 0.0, soft_force])
    force += rng.normal(0.0, 1.5, 3)  # sensor offset
    force += rng.normal(0.0, sigma, force.shape)
    torque = rng.normal(0.0, sigma * 0.02, force.shape)
    demo = Demonstration.from_arrays(t, q, wrench=np.hstack([force, torque]))
    return demo, truth, soft_interval, directions


def _match(found, truth):
    """Pairs each true transition with the detected one of its kind nearest
    in time; returns (errors, unmatched detections)."""
    errors, used = [], set()
    for time, kind in truth:
        candidates = [i for i, c in enumerate(found)
                      if c.kind == kind and i not in used]
        if not candidates:
            errors.append(np.inf)
            continue
        best = min(candidates, key=lambda i: abs(found[i].time - time))
        errors.append(found[best].time - time)
        used.add(best)
    return np.array(errors), [c for i, c in enumerate(found)
                              if i not in used]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sigma", [0.1, 0.3, 0.5])
def test_detects_steps_and_ramps_within_10_ms_without_false_positives(
        seed, sigma):
    demo, truth, (soft_start, soft_end), _ = synthetic(seed, sigma)
    with pytest.warns(UserWarning) as caught:
        found = detect_contacts(demo)
    errors, extra = _match(found, truth)
    assert np.all(np.abs(errors) <= TOLERANCE), errors
    assert [c.kind for c in found] == ["touchdown", "liftoff"] * 5
    # The soft contact (no rate peak) is found by its level, each of its
    # transitions placed on its 0.5 s ramp — where the force leaves
    # (regains) a quarter of the 2 N level threshold around the free level,
    # 50 ms inside the ramp without noise —, with a warning each; no other
    # transition.
    assert [c.kind for c in extra] == ["touchdown", "liftoff"]
    assert soft_start <= extra[0].time <= soft_start + 0.5, extra
    assert soft_end - 0.5 <= extra[1].time <= soft_end, extra
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2 and "touch-down before" in messages[0] and \
        "too slow" in messages[1], messages


def test_contact_below_the_level_threshold_is_missed_and_added_by_hand():
    # 1.5 N: below the 2 N level threshold (the recording's noise is well
    # below it), so not a contact to the detector.
    demo, truth, (soft_start, soft_end), _ = synthetic(3, 0.3,
                                                       soft_force=1.5)
    assert detection_signals(demo).level_threshold == 2.0
    found = detect_contacts(demo)
    assert not any(soft_start - 0.05 < c.time < soft_end + 0.05
                   for c in found)
    demo = demo.with_contacts(found)
    demo = add_contact(demo, soft_start + 0.0004, "touchdown",
                       normal=[0, 0, 2])
    demo = add_contact(demo, soft_end, "liftoff", normal=[0, 0, 1])
    added = [c for c in demo.contacts if soft_start - 0.01 < c.time <
             soft_end + 0.01]
    assert [c.kind for c in added] == ["touchdown", "liftoff"]
    # Snapped to the nearest sample, q taken from it, normal normalised.
    k = int(round(soft_start * RATE_HZ))
    assert added[0].index == k and added[0].time == demo.t[k]
    np.testing.assert_array_equal(added[0].q, demo.q[k])
    np.testing.assert_allclose(added[0].normal, [0, 0, 1])
    assert len(demo.contacts) == len(found) + 2
    # Contacts are kept in time order.
    assert [c.index for c in demo.contacts] == sorted(
        c.index for c in demo.contacts)


def test_normal_is_the_direction_of_the_mean_contact_force():
    demo, _, _, directions = synthetic(4, 0.5, soft=False)
    found = detect_contacts(demo)
    assert len(found) == len(directions)
    for contact, direction in zip(found, directions):
        angle = np.degrees(np.arccos(np.clip(contact.normal @ direction,
                                             -1, 1)))
        assert angle < 1.0, (contact, direction)


@pytest.mark.filterwarnings("ignore:detect_contacts")  # the soft one
def test_sign_convention_and_offset_do_not_change_the_times():
    demo, truth, _, _ = synthetic(5, 0.3)
    found = detect_contacts(demo)
    flipped = dataclasses.replace(demo, wrench=-demo.wrench + 7.0)
    found_flipped = detect_contacts(flipped)
    assert [(c.index, c.kind) for c in found_flipped] == \
        [(c.index, c.kind) for c in found]
    for a, b in zip(found, found_flipped):
        np.testing.assert_allclose(a.normal, -b.normal, atol=1e-9)


@pytest.mark.parametrize("slow", ["lift-off", "touch-down"])
def test_an_undetectable_transition_is_reported_and_does_not_shift_pairing(
        slow):
    """A contact whose lift-off (or touch-down) is a slow 4 N ramp over 0.3 s
    (13 N/s), then a sharp contact: the slow transition is reported and
    placed by level, every sharp one is still found with the right kind."""
    t = np.arange(0, 4, 1 / RATE_HZ)
    rise, fall = (0.0, 0.3) if slow == "lift-off" else (0.3, 0.0)
    profile = 4.0 * _profile(t, 0.5, 1.2, rise, fall) + \
        10.0 * _profile(t, 2.0, 3.0, 0.0, 0.0)
    force = np.zeros((t.size, 6))
    force[:, 2] = profile
    force[:, :3] += np.random.default_rng(11).normal(0, 0.3, (t.size, 3))
    demo = Demonstration.from_arrays(
        t, np.tile(robot.FR3_READY_Q, (t.size, 1)), wrench=force)
    if slow == "touch-down":
        # The slow touch-down is placed where the force left the
        # free-motion level, inside its ramp, with a warning: the result
        # stays an alternation that starts with a touch-down.
        with pytest.warns(UserWarning, match="a touch-down .*was not detected"):
            found = detect_contacts(demo)
        assert found[0].kind == "touchdown" and 0.5 <= found[0].time < 0.8
        found = found[1:]
        sharp = [(1.2, "liftoff"), (2.0, "touchdown"), (3.0, "liftoff")]
    else:
        # The slow lift-off of a detected contact is placed where the force
        # comes back to the free-motion level, inside its ramp, with a
        # warning.
        with pytest.warns(UserWarning, match="lift-off at t = .* too slow"):
            found = detect_contacts(demo)
        inferred = [c for c in found if c.kind == "liftoff" and c.time < 2]
        assert len(inferred) == 1 and 1.2 < inferred[0].time <= 1.5
        found = tuple(c for c in found if c is not inferred[0])
        sharp = [(0.5, "touchdown"), (2.0, "touchdown"), (3.0, "liftoff")]
    errors, extra = _match(found, sharp)
    assert np.all(np.abs(errors) <= TOLERANCE) and extra == []


def _minimum_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


@pytest.mark.parametrize("shape", ["straight", "minimum jerk"])
def test_noisy_recording_is_timed_by_least_squares_ramps(shape):
    """1.3 N of noise at 1 kHz (a quarter of the level threshold is inside
    the noise): a 30 N press with 0.2 s ramps is timed by the ramp fitted
    through the raw samples — a straight ramp exactly (within the noise,
    ≈ 1 ms here), a minimum-jerk one (a human's push) late at the
    touch-down and early at the lift-off by 0.19 of its duration, the
    documented bias of a straight-ramp model on a smooth onset."""
    rng = np.random.default_rng(12)
    t = np.arange(0.0, 4.0, 1e-3)
    rise = fall = 0.2
    start, stop = 1.0, 2.6
    ramp = (lambda x: np.clip(x, 0, 1)) if shape == "straight" else \
        _minimum_jerk
    profile = ramp((t - start) / rise) - ramp((t - stop) / fall)
    force = profile[:, None] * np.array([0.0, 0.0, 30.0]) + rng.normal(
        0.0, 1.3, (t.size, 3))
    demo = Demonstration.from_arrays(
        t, np.tile(robot.FR3_READY_Q, (t.size, 1)),
        wrench=np.hstack([force, np.zeros_like(force)]))
    assert detection_signals(demo).timing == "ramp"
    touchdown, liftoff = detect_contacts(demo)
    bias = 0.0 if shape == "straight" else 0.19 * rise
    assert touchdown.time - start == pytest.approx(bias, abs=0.005)
    assert liftoff.time - (stop + fall) == pytest.approx(-bias, abs=0.005)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_press_below_the_threshold_then_a_drift_is_not_a_contact(seed):
    """In 1.3 N of noise at 100 Hz (level threshold ≈ 3.8 N): a 3 N press
    (not found, or found as one contact) and, after it, the free level
    drifting by 1.5 N as the arm moves (an estimated wrench's offset
    follows the posture), then a 15 N press. The weak press's fall back
    to the free level is not taken for a touch-down, and the strong press
    is found."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 12.0, 0.01)
    weak = _profile(t, 2.0, 3.2, 0.15, 0.15) * 3.0
    drift = 1.5 * _minimum_jerk((t - 4.0) / 2.0)
    strong = _profile(t, 8.0, 9.5, 0.15, 0.15) * 15.0
    force = (weak + strong)[:, None] * np.array([0.0, 0.0, 1.0]) + \
        drift[:, None] * np.array([0.0, 0.6, -0.8]) + \
        rng.normal(0.0, 1.3, (t.size, 3))
    demo = Demonstration.from_arrays(
        t, np.tile(robot.FR3_READY_Q, (t.size, 1)),
        wrench=np.hstack([force, np.zeros_like(force)]))
    found = detect_contacts(demo)
    kinds = [c.kind for c in found]
    assert kinds in (["touchdown", "liftoff"] * 2,
                     ["touchdown", "liftoff"]), found
    if len(found) == 4:  # the weak press, as one contact overlapping it
        assert found[0].time < 3.35 and found[1].time > 2.0, found
    touchdown, liftoff = found[-2:]
    assert 8.0 - 0.01 <= touchdown.time <= 8.15 + 0.01, found
    assert 9.5 - 0.01 <= liftoff.time <= 9.65 + 0.01, found


@pytest.mark.filterwarnings("ignore:detect_contacts")  # the soft one
def test_imposed_normal():
    demo, _, _, _ = synthetic(6, 0.2)
    found = detect_contacts(demo, normal=[0, 0, -3])
    assert found and all(np.array_equal(c.normal, [0, 0, -1]) for c in found)


def test_free_motion_with_noise_has_no_contacts():
    demo, _, _, _ = synthetic(7, 0.5, soft=False)
    t = demo.t
    quiet = np.random.default_rng(7).normal(0, 0.5, demo.wrench.shape) + 2.0
    demo = dataclasses.replace(demo, wrench=quiet)
    assert detect_contacts(demo) == ()
    signals = detection_signals(demo)
    # At 1 kHz the threshold is the floor of the 20 Hz cutoff, 100 N/s,
    # above every noise peak (σ = 0.5 N).
    assert signals.rate_threshold == 100.0
    assert signals.rate.max() < signals.rate_threshold
    assert t.size == demo.num_samples


def test_recording_that_starts_in_contact():
    t = np.arange(0, 2, 1 / RATE_HZ)
    force = np.zeros((t.size, 6))
    force[t < 1.0, 2] = 10.0
    force[:, :3] += np.random.default_rng(8).normal(0, 0.3, (t.size, 3))
    demo = Demonstration.from_arrays(
        t, np.tile(robot.FR3_READY_Q, (t.size, 1)), wrench=force)
    # Assuming free motion at the start (the default), any change of the
    # force level is a touch-down: offsets and sign conventions are unknown.
    (assumed,) = detect_contacts(demo)
    assert assumed.kind == "touchdown"
    for initial_state in ("contact", "auto"):
        (liftoff,) = detect_contacts(demo, initial_state=initial_state)
        assert liftoff.kind == "liftoff"
        assert abs(liftoff.time - 1.0) <= TOLERANCE
        np.testing.assert_allclose(liftoff.normal, [0, 0, 1], atol=0.01)


def test_torque_source_with_a_known_external_torque():
    """No wrench: detection from τ − (M q̈ + C q̇ − τ_g), here a recording
    whose torques are the model's inverse dynamics plus −Jᵀ F for a
    force step F on the TCP."""
    from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    t = np.arange(0, 3, 1 / RATE_HZ)
    q = robot.FR3_READY_Q + 0.2 * np.sin(2 * np.pi * 0.3 * t)[:, None]
    v = 0.2 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t)[:, None] * \
        np.ones(7)
    vdot = -0.2 * (2 * np.pi * 0.3) ** 2 * np.sin(
        2 * np.pi * 0.3 * t)[:, None] * np.ones(7)
    f_W = _profile(t, 1.0, 2.0, 0.0, 0.02)[:, None] * np.array([0, 0, 15.0])
    tau = np.empty_like(q)
    for k in range(t.size):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, robot.GetTcpFrame(plant),
            np.zeros(3), plant.world_frame(), plant.world_frame())
        tau[k] = plant.CalcInverseDynamics(context, vdot[k], forces) - \
            J.T @ f_W[k]
    tau += np.random.default_rng(9).normal(0, 0.05, tau.shape)
    demo = Demonstration.from_arrays(t, q, dq=v, tau=tau)
    found = detect_contacts(demo)
    assert [c.kind for c in found] == ["touchdown", "liftoff"]
    errors, _ = _match(found, [(1.0, "touchdown"), (2.02, "liftoff")])
    assert np.all(np.abs(errors) <= TOLERANCE), errors
    assert all(c.normal is None for c in found)
    # Gravity only is not enough while the arm accelerates: the inertial
    # torques are not contact, and must not be taken for one.
    assert detection_signals(demo).rate[:900].max() < 20.0


def test_the_model_torques_are_the_robots_inverse_dynamics():
    """The torque source subtracts robot.inverse_dynamics (the one
    definition, also used to generate tests/real_like.py's τ_J): at rest it
    is −τ_g, the torque that holds the arm against gravity."""
    plant = robot.SharedFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    q = robot.FR3_READY_Q + np.array([[0.0] * 7, [0.3, -0.2, 0.1, 0.2,
                                                  -0.4, 0.3, 0.5]])
    rest = np.zeros_like(q)
    tau = robot.inverse_dynamics(q, rest, rest)
    for k in range(q.shape[0]):
        plant.SetPositions(context, q[k])
        np.testing.assert_allclose(
            tau[k], -plant.CalcGravityGeneralizedForces(context), atol=1e-9)


# -- a Drake simulation: the tool tip pressed onto a table -----------------

TABLE_GAP = 0.01  # m between the tip sphere and the table top at ready
FRICTION = 0.3


def simulate_touchdown():
    """The FR3 (implicit joint PD + gravity feed-forward) follows a joint
    target that moves the TCP 3 cm down and back; the table is 1 cm below the
    tip. Logs state, net actuation torque and the contact wrench on the tool
    (base frame, force first, moment about the TCP) at 1 kHz for 1.8 s."""
    from pydrake.common.value import AbstractValue
    from pydrake.geometry import AddContactMaterial, Box, ProximityProperties
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import (AddMultibodyPlant, ContactModel,
                                         ContactResults, CoulombFriction,
                                         MultibodyPlantConfig)
    from pydrake.multibody.tree import (JacobianWrtVariable,
                                        JointActuatorIndex, PdControllerGains)
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    control_plant = robot.MakeFr3Plant()

    class GravityFeedForward(LeafSystem):
        def __init__(self):
            super().__init__()
            self._context = control_plant.CreateDefaultContext()
            self.DeclareVectorInputPort("fr3.state", 14)
            self.DeclareVectorOutputPort("fr3.torque", 7, self._calc)

        def _calc(self, context, output):
            control_plant.SetPositions(
                self._context, self.get_input_port().Eval(context)[:7])
            output.SetFromVector(
                -control_plant.CalcGravityGeneralizedForces(self._context))

    class ToolWrench(LeafSystem):
        """Σ of the point-contact forces on the tool, F_T_W about the TCP."""

        def __init__(self, tool_body):
            super().__init__()
            self._tool = tool_body
            self._context = control_plant.CreateDefaultContext()
            self._tcp = robot.GetTcpFrame(control_plant)
            self.DeclareAbstractInputPort(
                "contact_results", AbstractValue.Make(ContactResults()))
            self.DeclareVectorInputPort("fr3.state", 14)
            self.DeclareVectorOutputPort("wrench", 6, self._calc)

        def _calc(self, context, output):
            results = self.get_input_port(0).Eval(context)
            control_plant.SetPositions(
                self._context, self.get_input_port(1).Eval(context)[:7])
            p_WT = self._tcp.CalcPoseInWorld(self._context).translation()
            f, m = np.zeros(3), np.zeros(3)
            for i in range(results.num_point_pair_contacts()):
                info = results.point_pair_contact_info(i)
                if info.bodyB_index() == self._tool:
                    f_i = info.contact_force()  # on B, at the contact point
                elif info.bodyA_index() == self._tool:
                    f_i = -info.contact_force()
                else:
                    continue
                f += f_i
                m += np.cross(info.contact_point() - p_WT, f_i)
            output.SetFromVector(np.concatenate([f, m]))

    builder = DiagramBuilder()
    # Unsampled output ports: the logged torque and contact results belong
    # to the logged state (a sampled port holds zeros before the first step).
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.001, use_sampled_output_ports=False), builder)
    fr3 = robot.AddFr3(plant)
    plant.set_contact_model(ContactModel.kPoint)
    # Franka's joint-impedance example gains, N·m/rad and N·m·s/rad.
    kp = [600, 600, 600, 600, 250, 150, 50]
    kd = [50, 50, 50, 20, 20, 20, 10]
    for j in range(plant.num_actuators()):
        plant.get_mutable_joint_actuator(JointActuatorIndex(j)) \
            .set_controller_gains(PdControllerGains(p=kp[j], d=kd[j]))
    properties = ProximityProperties()
    AddContactMaterial(dissipation=2.0, point_stiffness=1e5,
                       friction=CoulombFriction(FRICTION, FRICTION),
                       properties=properties)
    context = control_plant.CreateDefaultContext()
    control_plant.SetPositions(context, robot.FR3_READY_Q)
    tcp = robot.GetTcpFrame(control_plant)
    p_tcp = tcp.CalcPoseInWorld(context).translation()
    table_top = p_tcp[2] - 0.01 - TABLE_GAP  # tip sphere radius 1 cm
    plant.RegisterCollisionGeometry(
        plant.world_body(),
        RigidTransform([p_tcp[0], p_tcp[1], table_top - 0.025]),
        Box(0.4, 0.4, 0.05), "table", properties)
    plant.Finalize()

    J = control_plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kQDot, tcp, np.zeros(3),
        control_plant.world_frame(), control_plant.world_frame())
    down = np.linalg.pinv(J) @ np.array([0, 0, 0, 0, 0, -0.03])
    times = [0.0, 0.2, 0.5, 1.0, 1.3, 1.6]
    amount = [0, 0, 1, 1, 0, 0]
    knots = np.array([robot.FR3_READY_Q + a * down for a in amount]).T
    target = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.CubicShapePreserving(
            times, knots, zero_end_point_derivatives=True),
        output_derivative_order=1))
    builder.Connect(target.get_output_port(),
                    plant.get_desired_state_input_port(fr3))
    gravity = builder.AddSystem(GravityFeedForward())
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port())
    builder.Connect(gravity.get_output_port(),
                    plant.get_actuation_input_port())
    wrench = builder.AddSystem(ToolWrench(
        plant.GetBodyByName("wiping_tool").index()))
    builder.Connect(plant.get_contact_results_output_port(),
                    wrench.get_input_port(0))
    builder.Connect(plant.get_state_output_port(), wrench.get_input_port(1))
    loggers = [LogVectorOutput(port, builder, 0.001) for port in (
        plant.get_state_output_port(), plant.get_net_actuation_output_port(),
        wrench.get_output_port())]
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root),
                       robot.FR3_READY_Q)
    simulator.AdvanceTo(1.8)
    state_log, torque_log, wrench_log = (log.FindLog(root)
                                         for log in loggers)
    return state_log, torque_log, wrench_log, table_top


@pytest.fixture(scope="module")
def touchdown_logs():
    return simulate_touchdown()


def _true_contact_interval(wrench_log):
    t = wrench_log.sample_times()
    in_contact = np.flatnonzero(
        np.linalg.norm(wrench_log.data()[:3], axis=0) > 0)
    return t[in_contact[0]], t[in_contact[-1]]


def test_simulated_wrench_obeys_the_equations_of_motion(touchdown_logs):
    """The logged wrench is what Drake applied: τ − (M v̇ + C v − τ_g) =
    −Jᵀ F at every sample, v̇ the logged velocities' forward difference
    (checks the test harness itself, through Drake's inverse dynamics; the
    discrete solver's implicit terms leave a few mN·m at the impact)."""
    from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces

    state_log, torque_log, wrench_log, _ = touchdown_logs
    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    t = state_log.sample_times()
    x, tau, w = (log.data().T for log in (state_log, torque_log,
                                          wrench_log))
    for k in range(t.size - 1):
        plant.SetPositions(context, x[k, :7])
        plant.SetVelocities(context, x[k, 7:])
        forces.SetZero()
        plant.CalcForceElementsContribution(context, forces)
        vdot = (x[k + 1, 7:] - x[k, 7:]) / (t[k + 1] - t[k])
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, robot.GetTcpFrame(plant),
            np.zeros(3), plant.world_frame(), plant.world_frame())
        external = tau[k] - plant.CalcInverseDynamics(context, vdot, forces)
        np.testing.assert_allclose(
            external, -J.T @ np.concatenate([w[k, 3:], w[k, :3]]), atol=0.01)
    middle = (t > 0.6) & (t < 1.0)
    assert np.all((w[middle, 2] > 5.0) & (w[middle, 2] < 100.0))  # pushes up


@pytest.mark.parametrize("source", ["wrench", "torque"])
def test_detects_a_simulated_touchdown_and_liftoff(touchdown_logs, source):
    state_log, torque_log, wrench_log, _ = touchdown_logs
    demo = Demonstration.from_vector_logs(
        state_log, torque_log=torque_log, wrench_log=wrench_log)
    start, end = _true_contact_interval(wrench_log)
    found = detect_contacts(demo, source=source)
    assert [c.kind for c in found] == ["touchdown", "liftoff"]
    assert abs(found[0].time - start) <= TOLERANCE, (found, start)
    assert abs(found[1].time - end) <= TOLERANCE, (found, end)
    if source == "wrench":
        # The contact force lies in the friction cone about the table's
        # normal (0, 0, 1), so does its mean.
        angle = np.arccos(found[0].normal[2])
        assert angle <= np.arctan(FRICTION) + 1e-3


def test_detects_a_simulated_touchdown_with_sensor_noise(touchdown_logs):
    state_log, _, wrench_log, _ = touchdown_logs
    rng = np.random.default_rng(10)
    demo = Demonstration.from_vector_logs(state_log, wrench_log=wrench_log)
    noisy = demo.wrench + np.concatenate(
        [rng.normal(0, 0.5, (demo.num_samples, 3)),
         rng.normal(0, 0.01, (demo.num_samples, 3))], axis=1)
    found = detect_contacts(dataclasses.replace(demo, wrench=noisy))
    start, end = _true_contact_interval(wrench_log)
    assert [c.kind for c in found] == ["touchdown", "liftoff"]
    assert abs(found[0].time - start) <= TOLERANCE
    assert abs(found[1].time - end) <= TOLERANCE


# -- options, annotation, errors ---------------------------------------------


@pytest.mark.parametrize("field, value", [
    ("cutoff_hz", 0.0), ("rate_threshold", -1.0), ("force_threshold", "2"),
    ("min_separation", float("nan")), ("filter_order", 0),
    ("filter_order", 2.5), ("liftoff_fraction", 1.0), ("source", "force"),
    ("initial_state", "unknown"), ("torque_model", "rnea"),
])
def test_bad_options_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ContactDetectionOptions(**{field: value})


def test_unknown_override_and_cutoff_above_nyquist():
    demo, _, _, _ = synthetic(0, 0.1, duration=3.0)
    with pytest.raises(ValueError, match="unknown detection option 'rate'"):
        detect_contacts(demo, rate=3)
    with pytest.raises(ValueError, match="cutoff_hz"):
        detect_contacts(demo, cutoff_hz=600.0)
    with pytest.raises(ValueError, match="normal"):
        detect_contacts(demo, normal=[0, 0, 0])


def test_nothing_to_detect_from():
    t = np.arange(0, 1, 1e-3)
    demo = Demonstration.from_arrays(t, np.tile(robot.FR3_READY_Q,
                                                (t.size, 1)))
    with pytest.raises(ValueError, match="add_contact"):
        detect_contacts(demo)
    with pytest.raises(ValueError, match="no wrench"):
        detect_contacts(demo, source="wrench")


@pytest.fixture
def annotated():
    t = np.arange(0, 1, 1e-3)
    demo = Demonstration.from_arrays(
        t, robot.FR3_READY_Q + 0.1 * t[:, None])
    demo = add_contact(demo, 0.2, "touchdown")
    return add_contact(demo, 0.6, "liftoff")


def test_add_contact_errors(annotated):
    with pytest.raises(ValueError, match="outside the recording"):
        add_contact(annotated, 5.0, "touchdown")
    with pytest.raises(ValueError, match="kind"):
        add_contact(annotated, 0.5, "touch")
    with pytest.raises(ValueError, match="two touchdown"):
        add_contact(annotated, 0.2003, "touchdown")
    with pytest.raises(ValueError, match="normal"):
        add_contact(annotated, 0.5, "touchdown", normal=[np.nan, 0, 1])


def test_remove_contact_by_position_time_and_value(annotated):
    first, second = annotated.contacts
    assert remove_contact(annotated, 0).contacts == (second,)
    assert remove_contact(annotated, -1).contacts == (first,)
    assert remove_contact(annotated, 0.6004).contacts == (first,)
    assert remove_contact(annotated, second).contacts == (first,)
    with pytest.raises(ValueError, match="does not exist"):
        remove_contact(annotated, 2)
    with pytest.raises(ValueError, match="no contact within"):
        remove_contact(annotated, 0.4)
    with pytest.raises(ValueError, match="time_or_index"):
        remove_contact(annotated, "0.2")
    with pytest.raises(ValueError, match="no annotated contacts"):
        remove_contact(remove_contact(remove_contact(annotated, 0), 0), 0)


def test_contact_transition_validation():
    q = robot.FR3_READY_Q
    with pytest.raises(ValueError, match="kind"):
        ContactTransition(0, 0.0, "impact", q)
    with pytest.raises(ValueError, match="index"):
        ContactTransition(-1, 0.0, "touchdown", q)
    with pytest.raises(ValueError, match="q"):
        ContactTransition(0, 0.0, "touchdown", q[:6])
    with pytest.raises(ValueError, match="time"):
        ContactTransition(0, float("inf"), "touchdown", q)
    c = ContactTransition(np.int64(3), 0.003, "liftoff", q, [1, 1, 0])
    assert c.index == 3 and isinstance(c.index, int)
    np.testing.assert_allclose(c.normal, [2 ** -0.5, 2 ** -0.5, 0])
    with pytest.raises(ValueError):
        c.q[0] = 1.0  # read-only


# -- a property: the transitions are a strict alternation in time ------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 32 - 1),
       rate=st.sampled_from([20.0, 100.0, 1000.0]),
       presses=st.integers(0, 6), sigma=st.floats(0.0, 2.0),
       initial_state=st.sampled_from(["free", "contact", "auto"]))
def test_transitions_alternate_strictly(seed, rate, presses, sigma,
                                        initial_state):
    """Random force signals — random presses (amplitude, ramps, duration,
    gaps, direction), white noise, an offset — give touchdown, liftoff, …
    at strictly increasing samples (a lift-off first only when the
    recording may start in contact)."""
    rng = np.random.default_rng(seed)
    duration = 12.0
    t = np.arange(0.0, duration, 1.0 / rate)
    force = np.zeros((t.size, 3))
    start = rng.uniform(0.0, 1.0)
    for _ in range(presses):
        rise, fall = rng.uniform(0.0, 0.3, 2)
        hold = rng.uniform(0.05, 2.0)
        if start + rise + hold + fall > duration:
            break
        direction = rng.normal(size=3)
        force += (rng.uniform(1.0, 30.0) * _profile(
            t, start, start + rise + hold, rise, fall))[:, None] * \
            direction / np.linalg.norm(direction)
        start += rise + hold + fall + rng.uniform(0.02, 1.5)
    force += rng.normal(0.0, 2.0, 3) + rng.normal(0.0, sigma + 1e-9,
                                                    force.shape)
    demo = Demonstration.from_arrays(
        t, np.tile(robot.FR3_READY_Q, (t.size, 1)),
        wrench=np.hstack([force, np.zeros_like(force)]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # missed-transition warnings
        found = detect_contacts(demo, initial_state=initial_state)
    indices = [c.index for c in found]
    assert all(b > a for a, b in zip(indices, indices[1:])), found
    kinds = [c.kind for c in found]
    if kinds and kinds[0] == "liftoff":
        assert initial_state != "free", found
    for a, b in zip(kinds, kinds[1:]):
        assert a != b, found
    # And with_contacts accepts them (no two transitions at one sample).
    assert demo.with_contacts(found).contacts == found
