"""The simulated operator: input validation, reproducible participants,
free-space guidance of the arm to the script's targets, and the reaction
delay and force limit on a real touch-down on the pipe."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from kinteach_drake import execute, robot, teach
from kinteach_drake.teach import (Hyperplane, ImpactAwareParams, Participant,
                                  Phase, SimulatedOperator, study_participants)

START = (0.45, 0.0, 0.40)  # m
POINT = (0.45, 0.15, 0.33)  # m, a free-space "surface point"
LIFT = 0.08  # m
HOLD = 2.0  # s


@pytest.fixture(scope="module")
def plant():
    return teach.MakeTeachingDiagram().plant


# -- validation ---------------------------------------------------------------

@pytest.mark.parametrize("kwargs, name", [
    (dict(kind="jump"), "kind"),
    (dict(kind="approach"), "to"),
    (dict(kind="wipe", to=(0.1, 0.2)), "to"),
    (dict(kind="wipe", to=(0.1, math.nan, 0.2)), "to"),
    (dict(kind="lift", speed=0.0), "speed"),
    (dict(kind="press", duration=-1.0), "duration"),
    (dict(kind="lift", height=math.inf), "height"),
    (dict(kind="press", force=-5.0), "force"),
])
def test_bad_phase(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        Phase(**kwargs)


@pytest.mark.parametrize("field, value", [
    ("stiffness", 0.0), ("stiffness", -100.0), ("approach_speed", math.nan),
    ("reaction_delay", -0.1), ("force_limit", 0.0), ("tremor", math.inf),
    ("press_force", "10"),
])
def test_bad_participant(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        Participant(**{field: value})


@pytest.mark.parametrize("n", [0, -3, 2.5, "4"])
def test_bad_study_size(n):
    with pytest.raises(ValueError, match="^n:"):
        study_participants(n)


def test_bad_operator_arguments(plant):
    script = [Phase("return")]
    person = Participant()
    for kwargs, name in [(dict(normal=(0, 0, 2)), "normal"),
                         (dict(cycles=0), "cycles"),
                         (dict(period=0.0), "period"),
                         (dict(contact_threshold=0.0), "contact_threshold"),
                         (dict(search_speed=-1.0), "search_speed")]:
        with pytest.raises(ValueError, match=f"^{name}:"):
            SimulatedOperator(plant, script, person, **kwargs)
    with pytest.raises(ValueError, match="^script:"):
        SimulatedOperator(plant, [], person)
    with pytest.raises(ValueError, match="^script:"):
        SimulatedOperator(plant, ["approach"], person)
    with pytest.raises(ValueError, match="^participant:"):
        SimulatedOperator(plant, script, {"stiffness": 400.0})


def test_study_participants_are_reproducible_and_in_range():
    a, b = study_participants(6, seed=3), study_participants(6, seed=3)
    assert a == b
    assert study_participants(6, seed=4) != a
    assert len({p.seed for p in a}) == 6  # distinct tremor per person
    for p in a:
        assert 0.4 <= p.approach_speed <= 1.0
        assert 0.08 <= p.wipe_speed <= 0.2
        assert 200 <= p.stiffness <= 600
        assert 0.10 <= p.reaction_delay <= 0.25
        assert 30 <= p.force_limit <= 60
        # D_h = 2ζ√(2 kg · K_h) with ζ in [0.5, 1].
        ratio = p.damping / (2 * math.sqrt(2.0 * p.stiffness))
        assert 0.5 <= ratio <= 1.0


# -- free space ----------------------------------------------------------

def _free_space_run(params, person, hold=HOLD):
    """A script in the air: move to POINT (a wipe with no press force), hold
    there HOLD s (a press with no force), lift, return to START; then
    ``hold`` s more. Returns the TCP position (m) when each phase ended, the
    TCP at the end, and the logs."""
    script = [Phase("wipe", to=POINT, speed=0.25),
              Phase("press", duration=HOLD),
              Phase("lift", height=LIFT, speed=0.2),
              Phase("return", speed=0.25)]
    teaching = teach.MakeTeachingDiagram(
        params=params,
        operator=lambda plant: SimulatedOperator(plant, script, person,
                                                 start=START))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context,
                             robot.solve_tcp_pose(teaching.plant, START))
    simulator.Initialize()
    phase = teaching.operator.GetOutputPort("phase")
    tcp = teaching.controller.GetOutputPort("tcp_state")
    op_context = teaching.operator.GetMyContextFromRoot(context)
    ctrl_context = teaching.controller.GetMyContextFromRoot(context)
    ended, current = {}, 0
    while context.get_time() < 15.0:
        simulator.AdvanceTo(context.get_time() + 0.002)
        index = int(phase.Eval(op_context)[0])
        if index != current:
            ended[script[current].kind] = tcp.Eval(ctrl_context)[:3].copy()
            current = index
        if index == -1:
            break
    assert current == -1, "the script did not finish in 15 s"
    simulator.AdvanceTo(context.get_time() + hold)
    return ended, tcp.Eval(ctrl_context)[:3].copy(), teaching.logs(context)


@pytest.mark.parametrize("params", [
    ImpactAwareParams(method="free"),
    # The state-dependent law with its surface 1.3 m below: inactive.
    ImpactAwareParams(method="state_dependent",
                      surfaces=(Hyperplane([0, 0, 1], [0, 0, -1.0]),)),
], ids=["free", "state_dependent_far"])
def test_operator_guides_the_tcp_to_its_targets(params):
    person = Participant(tremor=0.0, stiffness=400.0, damping=60.0,
                         force_limit=40.0, seed=1)
    ended, final, logs = _free_space_run(params, person)
    # At rest, the only force on the gravity-compensated arm is the hand's
    # spring, so the TCP settles on the hand: at the end of the hold and
    # after the return it is at the target (1 mm: what is left of the
    # lightly damped oscillation of the heavy arm on the hand's spring
    # after 2 s).
    np.testing.assert_allclose(ended["press"], POINT, atol=1e-3)
    np.testing.assert_allclose(final, START, atol=1e-3)
    # The hand went the whole way: the TCP passed the lift height.
    _, tcp = logs["tcp_state"]
    assert tcp[:, 2].max() >= POINT[2] + LIFT - 1e-3
    _, hand = logs["hand_force"]
    assert np.linalg.norm(hand, axis=1).max() <= person.force_limit + 1e-9


# -- touch-down on the pipe ----------------------------------------------

@pytest.fixture(scope="module")
def touchdown():
    """Gravity compensation, a fast approach onto the pipe top and a press,
    with the phase polled every millisecond."""
    person = Participant(approach_speed=0.6, reaction_delay=0.2,
                         force_limit=40.0, seed=2)
    touch = np.array([0.5, -0.1, robot.PIPE_AXIS_POINT[2]
                      + robot.PIPE_RADIUS + robot.TOOL_TIP_RADIUS])
    start = touch + [0.0, 0.0, 0.12]
    script = [Phase("approach", to=tuple(touch), speed=0.6),
              Phase("press", force=8.0, duration=0.5)]
    threshold = 2.0
    teaching = teach.MakeTeachingDiagram(
        params=ImpactAwareParams(method="free",
                                 surfaces=(teach.pipe_surface(),),
                                 torque_rate_limit=1000.0),
        environment="pipe",
        operator=lambda plant: SimulatedOperator(
            plant, script, person, start=tuple(start),
            contact_threshold=threshold))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context,
                             robot.solve_tcp_pose(teaching.plant, start))
    simulator.Initialize()
    phase = teaching.operator.GetOutputPort("phase")
    op_context = teaching.operator.GetMyContextFromRoot(context)
    switched = None
    while context.get_time() < 2.0:
        simulator.AdvanceTo(round(context.get_time() + 0.001, 9))
        if switched is None and phase.Eval(op_context)[0] == 1:
            switched = context.get_time()
    return dict(logs=teaching.logs(context), person=person, touch=touch,
                switched=switched, threshold=threshold)


def test_touchdown_detected_at_the_first_contact_sample(touchdown):
    t, wrench = touchdown["logs"]["wrench"]
    _, tcp = touchdown["logs"]["tcp_state"]
    (i,) = execute.detect_touchdowns(t, wrench[:, :3], min_gap=0.5)
    # The contact force logged at sample i acted during the plant step from
    # sample i − 1, the first state in which the tip (a 1 cm sphere)
    # penetrates the pipe: its centre, the TCP, is then nearer than
    # radius + tip radius to the pipe's axis (along world y), and was not
    # at the sample before.
    axis = robot.PIPE_AXIS_POINT
    reach = robot.PIPE_RADIUS + robot.TOOL_TIP_RADIUS
    distance = np.hypot(tcp[:, 0] - axis[0], tcp[:, 2] - axis[2])
    assert distance[i - 2] >= reach > distance[i - 1]
    # The approach speed before the contact acts: the TCP's descent over the
    # step to sample i − 1 (the plant integrates positions with the new
    # velocities).
    speed = execute.touchdown_speeds(tcp[:, 3:6], [0, 0, 1], [i - 1])[0]
    z = tcp[:, 2]
    assert speed == pytest.approx((z[i - 2] - z[i - 1]) / 0.001, rel=0.01)
    assert speed > 0.2  # gravity compensation: the hand's fast approach


def test_operator_reacts_after_its_reaction_delay(touchdown):
    t, wrench = touchdown["logs"]["wrench"]
    felt = np.flatnonzero(np.linalg.norm(wrench[:, :3], axis=1)
                          > touchdown["threshold"])[0]
    # The person perceives the force through a delay line of
    # reaction_delay; the approach ends at the first update after that.
    delay = touchdown["person"].reaction_delay
    assert touchdown["switched"] == pytest.approx(t[felt] + delay, abs=0.0025)
    _, hand = touchdown["logs"]["hand_force"]
    assert np.linalg.norm(hand, axis=1).max() <= \
        touchdown["person"].force_limit + 1e-9


def test_a_script_may_start_with_a_press_or_lift():
    """Without a surface point yet, press and lift refer to where the TCP
    starts (not to the world origin)."""
    person = Participant(tremor=0.0, damping=60.0, seed=1)
    script = [Phase("press", duration=0.3), Phase("lift", height=0.05,
                                                  speed=0.2)]
    teaching = teach.MakeTeachingDiagram(
        params=ImpactAwareParams(method="free"),
        operator=lambda plant: SimulatedOperator(plant, script, person))
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context,
                             robot.solve_tcp_pose(teaching.plant, START))
    simulator.Initialize()
    simulator.AdvanceTo(0.3)
    tcp = teaching.controller.GetOutputPort("tcp_state")
    ctrl_context = teaching.controller.GetMyContextFromRoot(context)
    np.testing.assert_allclose(tcp.Eval(ctrl_context)[:3], START, atol=2e-3)
    simulator.AdvanceTo(3.0)
    np.testing.assert_allclose(tcp.Eval(ctrl_context)[:3],
                               np.add(START, [0.0, 0.0, 0.05]), atol=2e-3)


# -- the one hand system -------------------------------------------------

def test_scripted_force_is_evaluated_at_the_output_time(plant):
    """TcpForceSource is the hand system with its force imposed: exactly
    force(t) at the time the outputs are evaluated, not a sampled value."""
    def force(t):
        return np.array([t, -2.0 * t, 3.0 + t])

    source = teach.TcpForceSource(plant, force)
    assert isinstance(source, teach.HandImpedance)
    assert not source.HasInputPort("tcp_state")
    context = source.CreateDefaultContext()
    spatial = source.GetOutputPort("spatial_forces")
    for t in (0.0123456, 0.0123457, 0.5):
        context.SetTime(t)
        (applied,) = spatial.Eval(context)
        assert applied.F_Bq_W.translational().tolist() == force(t).tolist()
        assert applied.F_Bq_W.rotational().tolist() == [0.0, 0.0, 0.0]
        assert source.GetOutputPort("hand_force").Eval(context).tolist() \
            == force(t).tolist()
    with pytest.raises(ValueError, match="^force:"):
        teach.TcpForceSource(plant, [0.0, 0.0, -5.0])


class _FixedHand(teach.HandDriver):
    """A hand held at h (m) moving at ḣ (m/s), with offset w (m)."""

    def __init__(self, h, h_dot, w):
        self.h, self.h_dot, self.w = (np.array(v, dtype=float)
                                      for v in (h, h_dot, w))

    def target(self, system, context, discrete_state, tcp, contact):
        return self.h, self.h_dot, self.w

    def position(self, system, context):
        return self.h


def _tcp_state(x, x_dot):
    return np.concatenate([x, x_dot, np.zeros(3), np.eye(3).ravel()])


@pytest.mark.parametrize("h, force_limit", [
    ((0.52, -0.03, 0.41), 1000.0),  # below the limit
    ((0.9, 0.4, 0.1), 40.0),  # saturated
])
def test_the_impedance_law(plant, h, force_limit):
    """F = sat_{F_max}(K·(h − x + w) + D·(ḣ − ẋ)), written once for every
    driver."""
    K, D = 350.0, 28.0
    x, x_dot = np.array([0.5, 0.0, 0.4]), np.array([0.1, -0.2, 0.05])
    driver = _FixedHand(h, (0.0, 0.3, 0.0), (0.001, 0.0, -0.002))
    hand = teach.HandImpedance(plant, driver, stiffness=K, damping=D,
                               force_limit=force_limit)
    assert not hand.HasInputPort("contact_wrench")
    assert not hand.HasOutputPort("phase")
    context = hand.CreateDefaultContext()
    hand.GetInputPort("tcp_state").FixValue(context, _tcp_state(x, x_dot))
    update = hand.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(update)
    force = hand.GetOutputPort("hand_force").Eval(context)
    expected = K * (driver.h - x + driver.w) + D * (driver.h_dot - x_dot)
    if np.linalg.norm(expected) > force_limit:
        expected *= force_limit / np.linalg.norm(expected)
        assert np.linalg.norm(force) == pytest.approx(force_limit)
    np.testing.assert_allclose(force, expected, rtol=1e-15)
    (applied,) = hand.GetOutputPort("spatial_forces").Eval(context)
    assert applied.F_Bq_W.translational().tolist() == force.tolist()
    assert hand.GetOutputPort("hand_position").Eval(context).tolist() == \
        driver.h.tolist()


def test_operator_first_update_is_the_law_on_its_start(plant):
    """The person's hand starts on the TCP at rest: the first update's
    force is the damping on the TCP velocity alone, −D_h·ẋ (no tremor)."""
    person = Participant(tremor=0.0, damping=60.0, seed=1)
    operator = SimulatedOperator(plant, [Phase("press", duration=0.3)],
                                 person)
    assert isinstance(operator, teach.HandImpedance)
    assert isinstance(operator.driver, teach.SimulatedPerson)
    assert (operator.stiffness, operator.damping, operator.force_limit) == (
        person.stiffness, person.damping, person.force_limit)
    x, x_dot = np.array(START), np.array([0.02, 0.0, -0.01])
    context = operator.CreateDefaultContext()
    operator.GetInputPort("tcp_state").FixValue(context, _tcp_state(x, x_dot))
    operator.GetInputPort("contact_wrench").FixValue(context, np.zeros(6))
    context.SetDiscreteState(operator.EvalUniquePeriodicDiscreteUpdate(
        context))
    np.testing.assert_array_equal(
        operator.GetOutputPort("hand_force").Eval(context),
        person.damping * (np.zeros(3) - x_dot))
    np.testing.assert_array_equal(
        operator.GetOutputPort("hand_position").Eval(context), x)
    assert operator.GetOutputPort("phase").Eval(context).tolist() == [0, 0]
