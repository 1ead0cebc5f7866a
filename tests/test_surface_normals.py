"""Contacts carry the touched surface's normal: taught onto a tilted slab
read from the scene, each detected contact gets the controller's logged normal,
which equals the slab's closed-form normal at the contact, where the
normal estimated from the contact force does not; it survives saving, the
path and the TOPP's contact-approach limit (eq. 15) uses it."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from kinteach_drake import plan, record, robot, teach
from kinteach_drake.experiments import surfaces as cases

TILT = np.radians(20.0)
NORMAL = np.array([-np.sin(TILT), 0.0, np.cos(TILT)])  # the top face's
TANGENT = np.array([np.cos(TILT), 0.0, np.sin(TILT)])
TOP = np.array([0.5, 0.0, 0.15])  # a point of the top face


def push(t):
    """15 N into the face and 8 N along it (the tip slides) for 0.6 s,
    then 20 N away from it (lift-off)."""
    return -15.0 * NORMAL + 8.0 * TANGENT if t < 0.6 else 20.0 * NORMAL


def box():
    from pydrake.math import RotationMatrix
    R = RotationMatrix.MakeYRotation(-TILT)  # z axis → NORMAL
    assert np.allclose(R.matrix()[:, 2], NORMAL)
    return robot.box_object("slab", TOP - 0.05 * NORMAL, (0.5, 0.4, 0.1), R)


@pytest.fixture(scope="module")
def taught():
    """A press and slide on a tilted slab read from the scene, with the
    teaching default law: the contact force leans off the normal by the
    sliding friction (μ = 0.3, 17°)."""
    params = teach.ImpactAwareParams(
        surfaces=(teach.SceneSurface("slab"),), p_ths=0.03)
    teaching = teach.MakeTeachingDiagram(params=params, scene=(box(),),
                                         hand_force=push)
    start = TOP + (robot.TOOL_TIP_RADIUS + 0.015) * NORMAL
    q0 = robot.solve_tcp_pose(teaching.plant, start)
    simulator = Simulator(teaching.diagram)
    context = simulator.get_mutable_context()
    teaching.SetInitialState(context, q0)
    simulator.Initialize()
    simulator.AdvanceTo(1.0)
    demo = record.demonstration_from_teaching(teaching, context)
    found = record.detect_contacts(demo)
    t, normals = record.surface_normals_from_teaching(teaching, context)
    return demo, found, record.with_surface_normals(found, t, normals)


def geometric_normal(demo, contact):
    """The slab's normal at the TCP of the contact (closed form)."""
    plant = robot.SharedFr3Plant()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, contact.q)
    p = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    R = np.column_stack([TANGENT, [0.0, 1.0, 0.0], NORMAL])
    return cases.box_distance(p, R, TOP - 0.05 * NORMAL,
                              (0.25, 0.2, 0.05))[1][0]


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0)))


def test_contacts_carry_the_touched_surfaces_normal(taught):
    demo, found, contacts = taught
    assert [c.kind for c in contacts] == ["touchdown", "liftoff"]
    for estimated, contact in zip(found, contacts):
        truth = geometric_normal(demo, contact)
        assert angle_deg(contact.normal, truth) < 0.5
        # The force direction leans off the normal (the hand pushes down,
        # friction holds the tip): the surface's normal is the better one.
        assert angle_deg(estimated.normal, truth) > 5.0


def test_the_normal_survives_saving_and_reaches_the_topp(taught, tmp_path):
    demo, _, contacts = taught
    demo = demo.with_contacts(contacts)
    loaded = record.load_demonstration(demo.save(tmp_path / "press.npz"))
    for a, b in zip(loaded.contacts, contacts):
        np.testing.assert_array_equal(a.normal, b.normal)
    path = plan.extract_path(loaded, n_points=60)
    assert [c.kind for c in path.contacts] == ["touchdown", "liftoff"]
    for path_contact, contact in zip(path.contacts, contacts):
        np.testing.assert_allclose(path_contact.normal, contact.normal,
                                   atol=1e-12)
    limits = plan.TOPPLimits(contact_speed=0.01, contact_neighbors=2)
    result = plan.solve_topp(path, limits=limits)
    plant = robot.SharedFr3Plant()
    for contact in path.contacts:
        k = int(np.argmin(np.abs(result.s - contact.s)))
        q = path.position(result.s[k:k + 1])
        dq = path.velocity(result.s[k:k + 1])
        zeta_prime = plan.contact_speed_coefficients(plant, q, dq,
                                                     [contact.normal])
        speed = abs(zeta_prime[0]) * np.sqrt(result.b[k])
        assert speed <= 0.01 * (1 + 1e-6)
