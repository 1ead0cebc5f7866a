"""Interactive teaching, driven headless: the test moves Meshcat's sliders
from code and presses the stop button through Meshcat's websocket."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat

from kinteach_drake import record, teach
from kinteach_drake.record import detect_contacts


def _msgpack_str(text):
    data = text.encode()
    assert len(data) < 32
    return bytes([0xA0 | len(data)]) + data


def press_button(meshcat, name):
    """What the browser sends when a button is clicked (msgpack map)."""
    meshcat._InjectWebsocketMessage(
        bytes([0x82]) + _msgpack_str("type") + _msgpack_str("button")
        + _msgpack_str("name") + _msgpack_str(name))


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def test_sliders_move_the_hand_into_contact_and_stop_saves(meshcat, tmp_path):
    start = np.array([0.5, -0.1, 0.42])
    script = [(0.3, start), (1.6, np.array([0.5, -0.1, 0.23])),
              (2.6, np.array([0.5, 0.0, 0.23])),
              (3.4, np.array([0.5, 0.0, 0.40]))]

    def drive(time, mc):
        for until, target in script:
            if time < until:
                for (name, _, _), value in zip(teach.SLIDERS, target):
                    mc.SetSliderValue(name, float(value))
                return
        press_button(mc, teach.STOP_BUTTON)

    session = teach.TeachInteractively(
        meshcat, start=start, realtime_rate=0.0, max_duration=10.0,
        on_chunk=drive, log=lambda *_: None)
    demo = record.demonstration_from_teaching(*session)
    assert 3.4 <= demo.duration < 4.0  # stopped by the button, not timeout
    contacts = detect_contacts(demo)
    assert [c.kind for c in contacts][:1] == ["touchdown"]
    path = tmp_path / "taught.npz"
    demo.save(path)
    assert path.stat().st_size > 1000
    # The controls are removed again.
    assert teach.STOP_BUTTON not in meshcat.GetButtonNames()


def test_slider_hand_pulls_with_the_impedance_law(meshcat):
    """MeshcatHand is the hand system driven by the sliders: once polled,
    the slider position h gives F = sat(K·(h − x) − D·ẋ)."""
    from pydrake.systems.analysis import Simulator

    plant = teach.MakeTeachingDiagram().plant
    start, h = np.array([0.5, -0.1, 0.42]), np.array([0.51, -0.08, 0.40])
    x, x_dot = np.array([0.5, -0.1, 0.41]), np.array([0.05, 0.0, -0.1])
    hand = teach.MeshcatHand(plant, meshcat, start, stiffness=300.0,
                             damping=25.0, force_limit=40.0)
    try:
        assert isinstance(hand, teach.HandImpedance)
        assert isinstance(hand.driver, teach.MeshcatSliders)
        for (name, _, _), value in zip(teach.SLIDERS, h):
            meshcat.SetSliderValue(name, float(value))
        simulator = Simulator(hand)
        context = simulator.get_mutable_context()
        hand.GetInputPort("tcp_state").FixValue(context, np.concatenate(
            [x, x_dot, np.zeros(3), np.eye(3).ravel()]))
        simulator.AdvanceTo(0.0305)  # a poll at 0.02, updates after it
        np.testing.assert_allclose(
            hand.GetOutputPort("hand_position").Eval(context), h)
        expected = 300.0 * (h - x) - 25.0 * x_dot
        assert np.linalg.norm(expected) < 40.0
        np.testing.assert_allclose(
            hand.GetOutputPort("hand_force").Eval(context), expected,
            rtol=1e-12)
    finally:
        for name, _, _ in teach.SLIDERS:
            meshcat.DeleteSlider(name)


def test_teaching_on_the_pipes_real_geometry(meshcat):
    """The browser's default surface (``kinteach teach``): the pipe's
    cylinder read from SceneGraph. The hand pushes down off the top line
    (3 cm toward the robot, where the tangent plane at the top is 9 mm
    above the pipe); the law brakes toward the real surface, the contact
    carries the pipe's gradient there, not +z."""
    from kinteach_drake.record import (surface_normals_from_teaching,
                                       with_surface_normals)
    from kinteach_drake.robot import (PIPE_AXIS_POINT, PIPE_RADIUS,
                                      TOOL_TIP_RADIUS)

    start = np.array([0.47, -0.1, 0.42])
    low = np.array([0.47, -0.1, 0.20])

    def drive(time, mc):
        target = start if time < 0.3 else low
        if time >= 3.0:
            press_button(mc, teach.STOP_BUTTON)
            return
        for (name, _, _), value in zip(teach.SLIDERS, target):
            mc.SetSliderValue(name, float(value))

    params = teach.ImpactAwareParams(surfaces=(teach.pipe_scene_surface(),),
                                     p_ths=0.15, v_ths=-0.002, profile="h5")
    session = teach.TeachInteractively(
        meshcat, params=params, start=start, realtime_rate=0.0,
        max_duration=10.0, on_chunk=drive, log=lambda *_: None)
    demo = record.demonstration_from_teaching(*session)
    contacts = with_surface_normals(
        detect_contacts(demo), *surface_normals_from_teaching(
            session.teaching, session.root_context))
    touch = next(c for c in contacts if c.kind == "touchdown")
    # The pipe's outward normal at the touched point: from its axis to the
    # TCP (the tip sphere's centre) at the contact's time.
    t_tcp, tcp = session.teaching.logs(session.root_context)["tcp_state"]
    p = tcp[int(np.argmin(np.abs(t_tcp - touch.time))), :3]
    radial = p - np.asarray(PIPE_AXIS_POINT)
    radial[1] = 0.0  # the axis runs along y
    assert np.linalg.norm(radial) == pytest.approx(
        PIPE_RADIUS + TOOL_TIP_RADIUS, abs=3e-3)
    expected = radial / np.linalg.norm(radial)
    np.testing.assert_allclose(touch.normal, expected, atol=0.02)
    assert touch.normal[0] < -0.3  # leans toward the robot, unlike +z
