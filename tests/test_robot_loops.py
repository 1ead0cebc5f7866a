"""The robot contract, the simulated FR3 and the loops (issue 19), all
against SimulatedFr3; pylibfranka only as an installed package whose types
and fields Fr3Robot uses (no robot is contacted)."""

import warnings

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from kinteach_drake import execute, hardware, plan, robot, teach
from kinteach_drake.hardware import (CollisionThresholds, JointPositions,
                                     RobotError, SimulatedFr3, Torques)
from kinteach_drake.plan import Trajectory

V_THS = -0.002


def smooth_plan(duration=1.0, amplitude=0.2, q0=robot.FR3_READY_Q):
    """A 1 kHz plan from rest to rest, minimum jerk: q0 + a·(10τ³ − 15τ⁴ +
    6τ⁵), τ = t/T (it passes kinteach check for these sizes)."""
    t = np.arange(int(round(duration * 1000)) + 1) / 1000.0
    tau = t / duration
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    q = q0 + amplitude * s[:, None]
    spline = CubicSpline(t, q, axis=0)
    return Trajectory(t=t, q=q, dq=spline(t, 1), ddq=spline(t, 2))


# -- the check, one command at a time -------------------------------------

def streams():
    plan_ = smooth_plan(0.8, 0.1)
    yield "smooth", plan_.q
    stepped = plan_.q.copy()
    k = np.arange(len(plan_.t) - 400)
    # an acceleration step of 6 rad/s² at sample 401 (second differences
    # a·T² from there: a jerk of 6000 rad/s³ in one cycle; the acceleration
    # stays under 10 rad/s²)
    stepped[400:, 3] += 6.0 * 1e-6 * k * (k + 1) / 2
    yield "acceleration step", stepped
    near = np.tile(robot.FR3_READY_Q, (300, 1))
    near[:, 0] = np.linspace(2.6, 2.74, 300)  # toward joint 1's limit 2.7437
    yield "near a position limit", near


@pytest.mark.parametrize("name,q", list(streams()), ids=lambda v: v
                         if isinstance(v, str) else "")
def test_stream_checker_gives_the_ratios_of_check_command_stream(name, q):
    limits = plan.TOPPLimits.preset("fr3")
    batch = execute.check_command_stream(q, limits)
    checker = execute.StreamChecker(limits, q[0])
    for row in q:
        checker.push(row)
    checker.finish()
    assert set(checker.worst) == set(execute.MOTION_QUANTITIES)
    for quantity, worst in checker.worst.items():
        np.testing.assert_allclose(worst, batch.ratio[quantity], rtol=1e-12,
                                   err_msg=quantity)


def test_stream_checker_reports_the_first_violation_where_the_batch_does():
    _, q = list(streams())[1]
    limits = plan.TOPPLimits.preset("fr3")
    checker = execute.StreamChecker(limits, q[0])
    found = [(k, v) for k, row in enumerate(q)
             if (v := checker.push(row)) is not None]
    k, violation = found[0]
    assert (violation.quantity, violation.joint) == ("jerk", 4)
    assert violation.value == pytest.approx(6.0 / 0.001, rel=0.01)
    assert k == 401
    # the third backward difference there, by hand
    third = (q[k] - 3 * q[k - 1] + 3 * q[k - 2] - q[k - 3]) / 0.001 ** 3
    assert violation.value == pytest.approx(third[3], rel=1e-9)
    assert violation.ratio == pytest.approx(abs(third[3]) / 5000.0)


# -- pylibfranka: what Fr3Robot sends and reads exists --------------------

def test_fr3robot_uses_only_what_pylibfranka_has():
    import pylibfranka

    from kinteach_drake.hardware import franka
    from kinteach_drake.hardware.contract import JointVelocities

    for ours, theirs, field in ((Torques, pylibfranka.Torques, "tau_J"),
                                (JointPositions, pylibfranka.JointPositions,
                                 "q"),
                                (JointVelocities, pylibfranka.JointVelocities,
                                 "dq")):
        values = [0.1 * (i + 1) for i in range(7)]
        sent = franka._to_pylibfranka(pylibfranka,
                                      ours(values, motion_finished=True))
        assert isinstance(sent, theirs)
        np.testing.assert_allclose(getattr(sent, field), values)
        assert sent.motion_finished is True
    for name in hardware.STATE_FIELDS + ("time", "last_motion_errors"):
        assert hasattr(pylibfranka.RobotState, name), name
    for name in hardware.ERROR_NAMES:
        assert hasattr(pylibfranka.Errors, name), name
    assert franka.error_of(pylibfranka.Errors()) is None
    for name in ("read_once", "set_collision_behavior", "start_torque_control",
                 "start_joint_position_control",
                 "start_joint_velocity_control", "automatic_error_recovery",
                 "stop"):
        assert callable(getattr(pylibfranka.Robot, name)), name
    assert pylibfranka.ControllerMode.JointImpedance is not None
    assert "readOnce" in dir(pylibfranka.ActiveControlBase)
    assert "writeOnce" in dir(pylibfranka.ActiveControlBase)


def test_nothing_listening_is_one_clear_error_quickly():
    import time

    started = time.perf_counter()
    with pytest.raises(hardware.contract.KinteachError) as caught:
        hardware.Fr3Robot("127.0.0.1")
    assert time.perf_counter() - started < 5.0
    message = str(caught.value)
    assert "127.0.0.1" in message and "\n" not in message


# -- torque control: gravity is the robot's --------------------------------

@pytest.mark.parametrize("near_a_plane", [False, True])
def test_the_command_is_the_law_without_its_gravity_term(near_a_plane):
    """τ_cmd + g(q) is the law's torque (computed on the plant with
    gravity), within and outside the damping region, with the normal
    decoupling acting."""
    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    q0 = robot.FR3_READY_Q
    plant.SetPositions(context, q0)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    params = teach.ImpactAwareParams(surfaces=(teach.Hyperplane(
        [0.0, 0.0, 1.0], p - [0.0, 0.0, 0.05]),) if near_a_plane else (),
        p_ths=0.15)
    law = hardware.TeachingLaw(params)
    reference = teach.ImpactAwareComplianceController(plant, params)
    stepper = hardware.SystemStepper(reference, {"fr3.state": np.r_[
        q0, np.zeros(7)]}, "fr3.actuation")
    stepper.initialize()
    rng = np.random.default_rng(1)
    previous = law.start(q0, np.zeros(7))
    J = robot.tcp_jacobian(plant, context)
    down = np.linalg.pinv(J[:3]) @ np.array([0.0, 0.0, -0.3])
    for _ in range(5):
        q = q0 + 0.01 * rng.standard_normal(7)
        v = 0.05 * rng.standard_normal(7) + down  # toward the plane
        tau = law.command(q, v)
        if near_a_plane:
            assert law.diagnostics()[2] > 0  # d*: the damping acts
        tau_law = stepper.step(**{"fr3.state": np.r_[q, v]})
        plant.SetPositions(context, q)
        g = -plant.CalcGravityGeneralizedForces(context)
        step = hardware.COMMAND_TORQUE_RATE * 0.001  # the rate limit
        expected = np.clip(tau_law - g, previous - step, previous + step)
        np.testing.assert_allclose(tau, expected, atol=1e-8)
        previous = expected


def test_the_command_rate_stays_under_the_robot_limit():
    law = hardware.TeachingLaw(teach.ImpactAwareParams())
    q0 = robot.FR3_READY_Q
    law.start(q0, np.zeros(7))
    first = law.command(q0, np.zeros(7)).copy()
    jumped = law.command(q0 + 0.2, np.zeros(7))  # the law wants a jump
    step = np.abs(jumped - first).max()
    assert step == pytest.approx(hardware.COMMAND_TORQUE_RATE * 0.001)
    assert step / 0.001 < hardware.MAX_TORQUE_RATE


def test_a_zero_torque_command_holds_the_arm_against_gravity():
    sim = SimulatedFr3()
    q0 = sim.read_once().q
    control = sim.start_torque_control()
    for _ in range(300):
        control.readOnce()
        control.writeOnce(Torques(np.zeros(7)))
    state = sim.read_once()
    assert np.abs(state.q - q0).max() < 1e-9
    # tau_J is the torque applied: gravity, the robot's own
    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    np.testing.assert_allclose(
        state.tau_J, -plant.CalcGravityGeneralizedForces(context), atol=1e-9)


def test_teaching_with_the_law_keeps_the_arm_where_it_is_without_a_hand():
    sim = SimulatedFr3()
    q0 = sim.read_once().q
    result = hardware.teach_loop(sim, teach.ImpactAwareParams(),
                                 duration=0.5)
    assert result.error is None and result.ended == "finished"
    # the law's g(q) left in the command would lift the arm by now
    assert np.abs(sim.read_once().q - q0).max() < 1e-6


# -- teaching into a plane ----------------------------------------------------

def test_teaching_into_a_plane_with_a_scripted_hand():
    """A hand throws the TCP at the table (15 N for 0.25 s, then a light
    1 N hold): the law brings it to the surface at ≤ 3·|v_ths|, and no
    reflex stops the robot."""
    plant = robot.SharedFr3Plant(with_tool=True)
    q0 = robot.solve_tcp_pose(plant, (0.5, 0.0, 0.30))

    def push(t):
        return np.array([0.0, 0.0, -15.0 if t < 0.25 else -1.0])

    sim = SimulatedFr3(environment="table", q0=q0, push=push)
    params = teach.ImpactAwareParams(
        surfaces=(teach.table_surface(),), p_ths=0.15, v_ths=V_THS,
        torque_rate_limit=1000.0)
    result = hardware.teach_loop(sim, params, duration=3.0)
    assert result.error is None and result.ended == "finished"
    demo = result.recording
    assert set(demo.channels) == {"q", "dq", "tau", "wrench", "tau_ext"}
    assert demo.num_samples == 3001
    # The contact force: the robot's external wrench less the hand's.
    contact = demo.wrench.copy()
    contact[:, :3] -= np.array([push(t) for t in demo.t])
    logs = {"wrench": (demo.t, contact),
            "state": (demo.t, np.hstack([demo.q, demo.dq]))}
    events = execute.touchdowns(logs, plant, (0.0, 0.0, 1.0), threshold=0.5)
    assert len(events) == 1
    # It came fast (the hand's throw), so the law did the braking.
    context = plant.CreateDefaultContext()
    speeds = []
    for q, v in zip(demo.q[::20], demo.dq[::20]):
        plant.SetPositions(context, q)
        speeds.append(abs((robot.tcp_jacobian(plant, context)[:3] @ v)[2]))
    assert max(speeds) > 0.2
    assert events[0]["approach_speed_mps"] <= 3 * abs(V_THS)


def test_teaching_onto_a_sphere_from_a_surfaces_file(tmp_path):
    """A surfaces file with a sphere: the simulated FR3 has the sphere in
    its world and the law reads its real geometry through SceneGraph. The
    hand throws the TCP straight down (15 N for 0.25 s) 2 cm off the
    sphere's top, where the normal leans by 17°, and lets go; x and y are
    held as in the surfaces experiment (free, the TCP would glide around
    the curved surface: the README's known limits). On the true sphere the
    law brakes it from > 0.2 m/s to a creep: within 1 cm of the surface it
    never approaches faster than 3·|v_ths| (a hand that keeps pushing
    breaks that by theory), and no reflex stops the robot."""
    from kinteach_drake.experiments.surfaces import HOLDS

    import json

    center, radius = np.array([0.5, 0.0, 0.1]), 0.06
    path = tmp_path / "surfaces.json"
    path.write_text(json.dumps({"surfaces": [
        {"kind": "sphere", "name": "ball", "center": center.tolist(),
         "radius": radius}]}))
    surfaces, scene = hardware.load_surfaces(path)
    assert [s.model_instance for s in surfaces] == ["ball"]
    plant = robot.SharedFr3Plant(with_tool=True)
    tip = radius + robot.TOOL_TIP_RADIUS
    x = center[0] - 0.02
    top = center[2] + np.sqrt(tip ** 2 - 0.02 ** 2)
    q0 = robot.solve_tcp_pose(plant, (x, 0.0, top + 0.15))

    def push(t):
        return np.array([0.0, 0.0, -15.0 if t < 0.25 else 0.0])

    sim = SimulatedFr3(q0=q0, scene=scene, push=push)
    params = teach.ImpactAwareParams(surfaces=surfaces, p_ths=0.15,
                                     v_ths=V_THS, torque_rate_limit=1000.0,
                                     **HOLDS)
    result = hardware.teach_loop(sim, params, duration=3.0, scene=scene)
    assert result.error is None and result.ended == "finished"
    demo = result.recording
    context = plant.CreateDefaultContext()
    gaps, rates = [], []
    for q, v in zip(demo.q, demo.dq):
        plant.SetPositions(context, q)
        p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
        n = (p - center) / np.linalg.norm(p - center)
        gaps.append(np.linalg.norm(p - center) - tip)
        rates.append(n @ (robot.tcp_jacobian(plant, context)[:3] @ v))
    gaps, rates = np.array(gaps), np.array(rates)
    assert np.max(-rates) > 0.2  # a fast approach: the law did the braking
    near = gaps <= 0.01
    assert near.any(), np.min(gaps)  # it came within 1 cm
    assert np.max(-rates[near]) <= 3 * abs(V_THS)
    assert np.min(gaps) > -1e-3  # and did not dig in


# -- reflexes and errors --------------------------------------------------------

def hold_still(sim, cycles):
    control = sim.start_joint_position_control()
    q = sim.read_once().q
    for _ in range(cycles):
        control.readOnce()
        control.writeOnce(JointPositions(q))
    return control


@pytest.mark.parametrize("force,reflex", [(30.0, False), (60.0, True)])
def test_an_external_push_above_the_threshold_is_a_cartesian_reflex(
        force, reflex):
    thresholds = CollisionThresholds().scaled(2.0)  # 40 N along z
    sim = SimulatedFr3(push=lambda t: np.array(
        [0.0, 0.0, -force if t > 0.1 else 0.0]))
    sim.set_collision_behavior(thresholds)
    if not reflex:
        hold_still(sim, 300)
        return
    with pytest.raises(RobotError) as caught:
        hold_still(sim, 300)
    error = caught.value
    assert error.name == "cartesian_reflex"
    assert 0.1 < error.time < 0.11
    assert "\n" not in error.line() and "cartesian_reflex" in error.line()
    with pytest.raises(RobotError, match="cartesian_reflex"):
        sim.start_torque_control()  # in reflex until recovery
    sim.automatic_error_recovery()
    sim.start_torque_control()


@pytest.mark.parametrize("rate,fails", [(990.0, False), (2000.0, True)])
def test_commanded_torque_steps_stop_with_the_discontinuity_error(rate,
                                                                  fails):
    sim = SimulatedFr3()
    control = sim.start_torque_control()
    tau = np.zeros(7)

    def run():
        for k in range(20):
            control.readOnce()
            if k == 10:
                tau[2] += rate * 0.001  # one step of `rate` N·m/s
            control.writeOnce(Torques(tau))

    if not fails:
        run()
        return
    with pytest.raises(RobotError) as caught:
        run()
    assert caught.value.name == "controller_torque_discontinuity"
    assert caught.value.joint == 3
    assert caught.value.time == pytest.approx(0.010)


def test_a_plan_with_an_acceleration_step_stops_with_its_error():
    plan_ = smooth_plan(0.8, 0.1)
    _, stepped = list(streams())[1]
    plan_ = Trajectory(t=plan_.t, q=stepped, dq=plan_.dq, ddq=plan_.ddq)
    assert not execute.check_trajectory(
        plan_, plan.TOPPLimits.preset("fr3")).passed  # kinteach check
    sim = SimulatedFr3(q0=plan_.q[0] + 0.02)
    result = hardware.execute_loop(sim, plan_)
    error = result.error
    assert result.ended == "error"
    assert error.name == "joint_motion_generator_acceleration_discontinuity"
    assert error.joint == 4
    # where the check finds it: the plan's sample 401, after the blend-in
    assert error.time == pytest.approx(result.extra["blend_s"] + 0.401,
                                       abs=1.5e-3)
    line = error.line()
    assert "\n" not in line and "t = " in line and "joint 4" in line
    assert result.recording is not None  # the log up to the stop


def test_lost_commands_are_extrapolated_and_too_many_stop_the_robot():
    plan_ = smooth_plan(0.5, 0.2)
    sim = SimulatedFr3(q0=plan_.q[0], late_commands={100, 101, 102})
    result = hardware.execute_loop(sim, plan_)
    assert result.error is None
    sim = SimulatedFr3(q0=plan_.q[0], late_commands={100, 101, 102, 103})
    result = hardware.execute_loop(sim, plan_)
    assert result.error.name == "communication_constraints_violation"
    assert result.error.time == pytest.approx(0.103)


def test_a_lost_command_is_replaced_by_constant_acceleration():
    sim = SimulatedFr3(late_commands={50})
    q0 = sim.read_once().q
    control = sim.start_joint_position_control()
    t = np.arange(60) * 0.001
    commands = q0 + 0.5 * 2.0 * t[:, None] ** 2  # constant acceleration
    for k in range(60):
        state, period = control.readOnce()
        if k == 51:
            # the robot's q_d of cycle 50 is the extrapolation, which
            # equals the command it did not get
            np.testing.assert_allclose(state.q_d, commands[50], atol=1e-12)
            assert period == pytest.approx(0.001)
            assert state.control_command_success_rate == pytest.approx(0.99)
        control.writeOnce(JointPositions(commands[k] + (
            1.0 if k == 50 else 0.0)))  # the late one would be a jump


def test_blend_in_is_jerk_limited_and_ends_at_the_first_sample():
    q_start = robot.FR3_READY_Q
    q_goal = q_start + np.array([0.3, -0.2, 0.1, 0.25, -0.3, 0.2, 0.4])
    q, dq, ddq = hardware.blend_in(q_start, q_goal)
    blend = hardware.BlendIn()
    fr3 = robot.GetFr3Limits()
    limits = plan.TOPPLimits.preset(
        "fr3", velocity=blend.velocity_scale * fr3.velocity * 1.001,
        acceleration=blend.acceleration_scale * fr3.acceleration * 1.001,
        jerk=blend.jerk_scale * fr3.jerk * 1.001)
    stream = np.vstack([q, q_goal])
    assert execute.check_command_stream(stream, limits.without(
        "torque", "torque_rate")).passed
    np.testing.assert_allclose(q[0], q_start)
    np.testing.assert_allclose(q[-1], q_goal, atol=1e-5)


# -- executing make demo's plan ---------------------------------------------------

@pytest.fixture(scope="module")
def demo_plan(tmp_path_factory):
    from kinteach_drake.experiments.wiping import run_wiping

    out = tmp_path_factory.mktemp("demo")
    with warnings.catch_warnings():  # the demo's own detection notes
        warnings.simplefilter("ignore", UserWarning)
        run_wiping(out, progress=lambda message: None)
    trajectory = plan.load_trajectory_csv(out / "trajectory.csv")
    logs = execute.SimulateExecution(trajectory, environment="pipe")
    return trajectory, execute.tracking_error(logs), execute.touchdowns(
        logs, logs["plant"], (0.0, 0.0, 1.0))


@pytest.mark.parametrize("mode", ["position", "torque"])
def test_executing_the_demo_plan_on_the_simulated_fr3(demo_plan, mode):
    trajectory, tracking, touchdowns = demo_plan
    sim = SimulatedFr3(environment="pipe", q0=trajectory.q[0] + 0.03)
    result = hardware.execute_loop(sim, trajectory, mode=mode, settle=0.5)
    assert result.error is None and result.ended == "finished"
    assert result.extra["blend_s"] > 0.1
    # The same touch-downs as the simulated execution (PD+ in a Drake
    # diagram), at the same times and speeds within 0.5 mm/s.
    ours = result.extra["touchdowns"]
    assert len(ours) == len(touchdowns) >= 3
    for a, b in zip(ours, touchdowns):
        assert a["time_s"] == pytest.approx(b["time_s"], abs=3e-3)
        assert a["approach_speed_mps"] == pytest.approx(
            b["approach_speed_mps"], abs=5e-4)
    # Tracking no worse than there: the diagram's PD+ sees the reference a
    # cycle late (its zero-order hold), the loop the current sample.
    assert 0 < result.extra["tracking"]["rms_rad"] <= tracking["rms_rad"]
    assert result.extra["tracking"]["max_rad"] <= 1.05 * tracking["max_rad"]


# -- ending a session --------------------------------------------------------

def test_a_stop_request_ends_teaching_cleanly_and_keeps_the_log():
    sim = SimulatedFr3()
    polls = []

    def should_stop():
        polls.append(sim.time)
        return sim.time >= 0.2

    result = hardware.teach_loop(sim, teach.ImpactAwareParams(),
                                 should_stop=should_stop)
    assert result.ended == "stopped" and result.error is None
    assert result.recording.duration == pytest.approx(0.2, abs=0.021)
    assert result.recording.meta["ended"] == "stopped"
    # the session is over: the robot takes a new one
    sim.start_torque_control()


def test_ctrl_c_ends_a_loop_at_a_cycle_boundary():
    import os
    import signal

    sim = SimulatedFr3()

    def press_ctrl_c():
        if sim.time >= 0.1:
            os.kill(os.getpid(), signal.SIGINT)
        return False

    result = hardware.teach_loop(sim, teach.ImpactAwareParams(),
                                 should_stop=press_ctrl_c, duration=5.0)
    assert result.ended == "stopped" and result.error is None
    assert result.recording.duration < 0.2
    sim.start_torque_control()  # ended with motion_finished, no error


# -- Fr3Robot's own logic, over a stand-in for pylibfranka -------------------

class _FakeLibfranka:
    """pylibfranka's surface as Fr3Robot uses it (names from the installed
    package's stub), backed by a SimulatedFr3: commands and states pass
    through Fr3Robot's conversions, errors through its error mapping."""

    class ControllerMode:
        JointImpedance = "JointImpedance"

    class Duration:
        def __init__(self, seconds):
            self._s = seconds

        def to_sec(self):
            return self._s

    class ControlException(RuntimeError):
        pass

    def __init__(self, **sim_options):
        lib = self

        def command_type(field):
            class Command:
                def __init__(self, values):
                    setattr(self, field, list(values))
                    self.motion_finished = False
            return Command

        self.Torques = command_type("tau_J")
        self.JointPositions = command_type("q")
        self.JointVelocities = command_type("dq")

        class Errors:
            def __init__(self, name=None):
                for flag in hardware.ERROR_NAMES:
                    setattr(self, flag, flag == name)

        class State:
            def __init__(self, state, error):
                for name in hardware.STATE_FIELDS:
                    value = getattr(state, name)
                    setattr(self, name, value if np.isscalar(value)
                            else list(value))
                self.time = lib.Duration(state.time)
                self.last_motion_errors = Errors(error)

        class Active:
            def __init__(self, robot_, session):
                self._robot, self._session = robot_, session

            def readOnce(self):
                state, period = self._session.readOnce()
                return State(state, None), lib.Duration(period)

            def writeOnce(self, command):
                ours = {lib.Torques: (Torques, "tau_J"),
                        lib.JointPositions: (JointPositions, "q")}
                kind, field = ours[type(command)]
                try:
                    self._session.writeOnce(kind(
                        getattr(command, field), command.motion_finished))
                except RobotError as error:
                    self._robot.error = error.name
                    raise lib.ControlException(
                        f"libfranka: Move command aborted: motion aborted by "
                        f"reflex! [\"{error.name}\"]") from None

        class Robot:
            def __init__(self, ip):
                self.sim = SimulatedFr3(**sim_options)
                self.error = None
                lib.robot = self

            def read_once(self):
                return State(self.sim.read_once(), self.error)

            def set_collision_behavior(self, *thresholds):
                self.sim.set_collision_behavior(CollisionThresholds(
                    *thresholds))

            def start_torque_control(self):
                return Active(self, self.sim.start_torque_control())

            def start_joint_position_control(self, mode):
                assert mode == lib.ControllerMode.JointImpedance
                return Active(self, self.sim.start_joint_position_control())

            def automatic_error_recovery(self):
                self.sim.automatic_error_recovery()
                self.error = None

            def stop(self):
                self.sim.stop()

        self.Robot = Robot


def test_fr3robot_runs_the_loops_and_reports_libfranka_errors(monkeypatch):
    from kinteach_drake.hardware import franka

    plan_ = smooth_plan(0.5, 0.1)
    fake = _FakeLibfranka(q0=plan_.q[0])
    monkeypatch.setattr(franka, "import_pylibfranka", lambda: fake)
    arm = hardware.Fr3Robot("127.0.0.1")  # the stand-in: nothing is contacted
    result = hardware.execute_loop(arm, plan_)
    assert result.error is None
    assert result.extra["tracking"]["rms_rad"] < 1e-3
    np.testing.assert_allclose(fake.robot.sim.read_once().q, plan_.q[-1],
                               atol=1e-3)
    # a push above the thresholds: the error comes back by libfranka's name
    fake = _FakeLibfranka(push=lambda t: np.array([0.0, 0.0, -90.0]))
    monkeypatch.setattr(franka, "import_pylibfranka", lambda: fake)
    arm = hardware.Fr3Robot("127.0.0.1")
    result = hardware.teach_loop(arm, teach.ImpactAwareParams(),
                                 duration=1.0)
    assert result.error.name == "cartesian_reflex"
    assert result.error.joint is None
    assert "motion aborted by reflex" in result.error.line()
    arm.automatic_error_recovery()
    assert arm.read_once().q.shape == (7,)


def test_bad_arguments_name_themselves():
    sim = SimulatedFr3()
    cases = [
        (lambda: SimulatedFr3(q0=[0.0] * 6), "q0"),
        (lambda: SimulatedFr3(push=3.0), "push"),
        (lambda: SimulatedFr3(realtime_rate=-1.0), "realtime_rate"),
        (lambda: SimulatedFr3(late_commands=["x"]), "late_commands"),
        (lambda: Torques([0.0] * 6), "tau_J"),
        (lambda: JointPositions([float("nan")] * 7), "q"),
        (lambda: CollisionThresholds(upper_force=(1.0,) * 5), "upper_force"),
        (lambda: CollisionThresholds(lower_torque=(30.0,) * 7),
         "lower_torque"),
        (lambda: CollisionThresholds().scaled(0.0), "factor"),
        (lambda: hardware.BlendIn(jerk_scale=2.0), "jerk_scale"),
        (lambda: hardware.blend_in(np.zeros(6), np.zeros(7)), "q_start"),
        (lambda: hardware.teach_loop(sim, teach.ImpactAwareParams(),
                                     duration=-1.0), "duration"),
        (lambda: hardware.TeachingLaw("h5"), "params"),
        (lambda: hardware.execute_loop(sim, smooth_plan(), mode="fast"),
         "mode"),
        (lambda: hardware.execute_loop(sim, np.zeros((3, 7))), "trajectory"),
        (lambda: hardware.execute_loop(sim, smooth_plan(), settle=-1.0),
         "settle"),
        (lambda: sim.set_collision_behavior((1, 2)), "thresholds"),
        (lambda: execute.StreamChecker(plan.TOPPLimits.preset("fr3"),
                                       [0.0] * 3), "q0"),
    ]
    for call, name in cases:
        with pytest.raises(ValueError, match=name):
            call()
    control = sim.start_torque_control()
    with pytest.raises(ValueError, match="command"):
        control.writeOnce(JointPositions(sim.read_once().q))


def test_an_external_torque_above_its_threshold_is_a_joint_reflex():
    # forces allowed, joint torques not: the push's Jᵀf trips a joint
    thresholds = CollisionThresholds(
        lower_torque=(5.0,) * 7, upper_torque=(5.0,) * 7,
        lower_force=(500.0,) * 6, upper_force=(500.0,) * 6)
    sim = SimulatedFr3(push=lambda t: np.array([0.0, 0.0, -20.0]))
    sim.set_collision_behavior(thresholds)
    with pytest.raises(RobotError) as caught:
        hold_still(sim, 50)
    # the robot's own Jᵀf: which joint feels most of the push
    plant = robot.MakeFr3Plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, sim.read_once().q)
    tau = robot.tcp_jacobian(plant, context)[:3].T @ [0.0, 0.0, -20.0]
    assert caught.value.name == "joint_reflex"
    assert caught.value.joint == int(np.argmax(np.abs(tau))) + 1


def test_a_runaway_joint_stops_with_the_velocity_violation():
    sim = SimulatedFr3()
    control = sim.start_torque_control()
    tau = np.zeros(7)
    with pytest.raises(RobotError) as caught:
        for _ in range(200):
            control.readOnce()
            tau[6] = min(tau[6] + 0.5, 3.0)  # 500 N·m/s up to 3 N·m
            control.writeOnce(Torques(tau))
    assert caught.value.name == "joint_velocity_violation"
    assert caught.value.joint == 7
    assert np.abs(sim.read_once().dq).max() == 0.0  # braked


def test_joint_velocity_commands_are_integrated_and_checked():
    from kinteach_drake.hardware import JointVelocities

    sim = SimulatedFr3()
    q0 = sim.read_once().q
    control = sim.start_joint_velocity_control()
    dq = np.zeros(7)
    for k in range(400):  # a ramp at 2 rad/s² to 0.2 rad/s on joint 1
        state, _ = control.readOnce()
        dq[0] = min(0.002 * k, 0.2)
        control.writeOnce(JointVelocities(dq))
    # q_d is the integral of the commands
    expected = q0[0] + 0.001 * sum(min(0.002 * k, 0.2) for k in range(399))
    assert state.q_d[0] == pytest.approx(expected, abs=1e-12)
    assert state.q[0] == pytest.approx(expected, abs=2e-3)  # tracked
    with pytest.raises(RobotError) as caught:
        control.readOnce()
        control.writeOnce(JointVelocities(dq + [0.0, 0.0, 0.5, 0, 0, 0, 0]))
    assert caught.value.name == \
        "joint_motion_generator_velocity_discontinuity"
    assert caught.value.joint == 3


@pytest.mark.parametrize("slow_cycles,fails", [(3, False), (4, True)])
def test_a_loop_slower_than_the_deadline_loses_its_commands(slow_cycles,
                                                            fails):
    import time

    sim = SimulatedFr3(deadline=0.001)
    control = sim.start_torque_control()

    def run():
        for k in range(30):
            state, _ = control.readOnce()
            if 10 <= k < 10 + slow_cycles:
                time.sleep(0.0015)  # this cycle's computation is too slow
            control.writeOnce(Torques(np.zeros(7)))
        return state

    if not fails:
        state = run()
        # 3 of the last 100 late (one more if the scheduler took the core
        # between a read and its write: this machine is shared)
        assert 0.96 <= state.control_command_success_rate <= 0.97
        return
    with pytest.raises(RobotError) as caught:
        run()
    assert caught.value.name == "communication_constraints_violation"
    assert caught.value.time == pytest.approx(0.013)
