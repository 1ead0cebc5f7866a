"""The FR3 model against the data file and independent computations."""

import json
import re

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from kinteach_drake import robot

PARAMS = json.loads((robot.MODELS_DIR / "fr3_parameters.json").read_text())


@pytest.fixture(scope="module")
def arm():
    plant = robot.MakeFr3Plant(with_tool=False)
    return plant, plant.CreateDefaultContext()


def dh_flange_pose(q):
    """Product of Craig's modified DH transforms from the data file."""
    rows = PARAMS["dh_craig_modified"]["rows"]
    X = np.eye(4)
    names = [f"joint{i}" for i in range(1, 8)] + ["flange"]
    for name, theta in zip(names, list(q) + [0.0]):
        a, d, alpha, _ = rows[name]
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        rot_x = np.array([[1, 0, 0, a], [0, ca, -sa, 0], [0, sa, ca, 0],
                          [0, 0, 0, 1]])
        rot_z = np.array([[ct, -st, 0, 0], [st, ct, 0, 0], [0, 0, 1, d],
                          [0, 0, 0, 1]])
        X = X @ rot_x @ rot_z
    return X


def test_flange_at_zero_configuration(arm):
    plant, context = arm
    plant.SetPositions(context, np.zeros(7))
    p = robot.GetFlangeFrame(plant).CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(p, [0.088, 0.0, 0.926], atol=1e-9)


@pytest.mark.parametrize("q", [
    robot.FR3_READY_Q,
    np.array([0.3, 0.5, -0.7, -1.9, 1.1, 2.2, -0.4]),
    np.array([-1.2, -0.8, 2.0, -0.5, -2.1, 1.0, 2.5]),
])
def test_flange_pose_equals_dh_product(arm, q):
    plant, context = arm
    plant.SetPositions(context, q)
    X_WF = robot.GetFlangeFrame(plant).CalcPoseInWorld(context)
    X_dh = dh_flange_pose(q)
    np.testing.assert_allclose(X_WF.translation(), X_dh[:3, 3], atol=1e-9)
    np.testing.assert_allclose(X_WF.rotation().matrix(), X_dh[:3, :3],
                               atol=1e-9)


def test_tcp_is_on_the_tool_axis_beyond_the_flange():
    plant = robot.MakeFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.FR3_READY_Q)
    X_WF = robot.GetFlangeFrame(plant).CalcPoseInWorld(context)
    p_WT = robot.GetTcpFrame(plant).CalcPoseInWorld(context).translation()
    expected = X_WF.translation() + X_WF.rotation().matrix()[:, 2] * PARAMS[
        "franka_hand"]["tcp_in_link8_z"]
    np.testing.assert_allclose(p_WT, expected, atol=1e-12)


def test_masses_equal_the_data_file(arm):
    plant, _ = arm
    fr3 = plant.GetModelInstanceByName("fr3")
    for link in PARAMS["links"]:
        body = plant.GetBodyByName(f"fr3_{link['name']}", fr3)
        assert body.default_mass() == pytest.approx(link["mass"], abs=1e-12)
    total = sum(link["mass"] for link in PARAMS["links"])
    assert total == pytest.approx(
        PARAMS["sanity_check_drake"]["total_mass_link0_to_link8"], abs=1e-3)


def test_inertias_equal_the_data_file_and_are_physical(arm):
    plant, _ = arm
    fr3 = plant.GetModelInstanceByName("fr3")
    for link in PARAMS["links"]:
        if link["mass"] == 0:
            continue
        body = plant.GetBodyByName(f"fr3_{link['name']}", fr3)
        M_BBo_B = body.default_spatial_inertia()
        np.testing.assert_allclose(M_BBo_B.get_com(), link["com_xyz"],
                                   atol=1e-12)
        I = link["inertia"]
        I_com = np.array([[I["ixx"], I["ixy"], I["ixz"]],
                          [I["ixy"], I["iyy"], I["iyz"]],
                          [I["ixz"], I["iyz"], I["izz"]]])
        M_BBcm = M_BBo_B.Shift(M_BBo_B.get_com())
        np.testing.assert_allclose(
            M_BBcm.CalcRotationalInertia().CopyToFullMatrix3(), I_com,
            atol=1e-12)
        moments = np.linalg.eigvalsh(I_com)
        assert np.all(moments > 0), link["name"]
        a, b, c = moments
        assert a + b >= c and b + c >= a and a + c >= b, link["name"]
        assert M_BBo_B.IsPhysicallyValid()


def test_gravity_torque_is_the_gradient_of_potential_energy(arm):
    plant, context = arm
    q0 = robot.FR3_READY_Q
    h = 1e-6
    gradient = np.zeros(7)
    for i in range(7):
        for sign in (+1, -1):
            q = q0.copy()
            q[i] += sign * h
            plant.SetPositions(context, q)
            gradient[i] += sign * plant.CalcPotentialEnergy(context) / (2 * h)
    plant.SetPositions(context, q0)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    np.testing.assert_allclose(tau_g, -gradient, atol=1e-6)
    # And the holding torque the data file reports (arm only).
    np.testing.assert_allclose(
        -tau_g, PARAMS["sanity_check_drake"]["holding_torque_ready_arm_only"],
        atol=1e-3)


def test_limits_read_from_the_plant_equal_the_data_file(arm):
    plant, _ = arm
    limits = robot.Fr3Limits.from_plant(plant)
    joints = [j for j in PARAMS["joints"] if j["type"] == "revolute"]
    np.testing.assert_array_equal(limits.position_lower,
                                  [j["lower"] for j in joints])
    np.testing.assert_array_equal(limits.position_upper,
                                  [j["upper"] for j in joints])
    np.testing.assert_array_equal(limits.velocity,
                                  [j["velocity"] for j in joints])
    np.testing.assert_array_equal(limits.effort, [j["effort"] for j in joints])
    np.testing.assert_array_equal(limits.acceleration,
                                  [j["acceleration"] for j in joints])
    np.testing.assert_array_equal(limits.jerk, [j["jerk"] for j in joints])
    np.testing.assert_array_equal(limits.torque_rate,
                                  [j["torque_rate"] for j in joints])


def test_models_use_no_url_outside_our_package():
    for path in robot.MODELS_DIR.iterdir():
        if path.suffix not in (".urdf", ".sdf", ".xml"):
            continue
        text = path.read_text()
        for url in re.findall(r"(?:package|https?|file)://[^\s\"'<>]+", text):
            if url.startswith("http://drake.mit.edu"):
                continue  # the XML namespace, not a resource
            assert url.startswith("package://kinteach_drake/"), (path, url)


def test_the_arm_loads_with_no_network_and_no_foreign_package():
    plant = MultibodyPlant(0.0)
    parser = robot.ConfigureParser(Parser(plant))
    assert set(parser.package_map().GetPackageNames()) >= {"kinteach_drake"}
    robot.AddFr3(plant)
    plant.Finalize()
    assert plant.num_positions() == 7 and plant.num_actuators() == 7


def test_urdf_is_in_sync_with_its_generator(tmp_path, monkeypatch):
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "make_fr3_urdf", robot.MODELS_DIR.parent / "tools" / "make_fr3_urdf.py")
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    monkeypatch.setattr(generator, "OUT", tmp_path / "fr3.urdf")
    generator.main()
    assert (tmp_path / "fr3.urdf").read_text() == (
        robot.MODELS_DIR / "fr3.urdf").read_text()


def test_add_fr3_rejects_unknown_option():
    with pytest.raises(ValueError, match="unknown option 'gripper'"):
        robot.AddFr3(MultibodyPlant(0.0), gripper=True)


def test_add_fr3_rejects_finalized_plant():
    plant = MultibodyPlant(0.0)
    plant.Finalize()
    with pytest.raises(ValueError, match="plant is already finalized"):
        robot.AddFr3(plant)


def test_add_fr3_rejects_second_arm_and_bad_base_pose():
    plant = MultibodyPlant(0.0)
    robot.AddFr3(plant)
    with pytest.raises(ValueError, match="already holds"):
        robot.AddFr3(plant)
    with pytest.raises(ValueError, match="base_pose"):
        robot.AddFr3(MultibodyPlant(0.0), base_pose=np.eye(4))


def test_base_pose_moves_the_arm():
    plant = MultibodyPlant(0.0)
    robot.AddFr3(plant, base_pose=RigidTransform([0.5, 0.0, 0.2]))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.zeros(7))
    p = robot.GetFlangeFrame(plant).CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(p, [0.588, 0.0, 1.126], atol=1e-9)


def test_limits_need_a_finalized_plant():
    plant = MultibodyPlant(0.0)
    robot.AddFr3(plant)
    with pytest.raises(ValueError, match="finalized"):
        robot.Fr3Limits.from_plant(plant)


@pytest.mark.parametrize("frame_name", ["tcp", "fr3_link8", "fr3_link4"])
def test_weld_merged_plant_has_the_same_dynamics(frame_name):
    """The merged copy (welded bodies folded into their parents) against the
    original: mass matrix, bias term, gravity, frame Jacobian, pose and bias
    acceleration at random states, and the body count it saves."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant = robot.MakeFr3Plant()
    frame = (robot.GetTcpFrame(plant) if frame_name == "tcp"
             else plant.GetFrameByName(frame_name))
    merged, merged_frame = robot.MakeWeldMergedPlant(plant, frame)
    assert merged.num_bodies() == plant.num_bodies() - 3  # link0, 8, tool
    assert merged.num_velocities() == 7
    c1, c2 = plant.CreateDefaultContext(), merged.CreateDefaultContext()
    W1, W2, z = plant.world_frame(), merged.world_frame(), np.zeros(3)
    kv = JacobianWrtVariable.kV
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = robot.FR3_READY_Q + 0.6 * rng.standard_normal(7)
        v = rng.standard_normal(7)
        for p, c in ((plant, c1), (merged, c2)):
            p.SetPositions(c, q)
            p.SetVelocities(c, v)
        pairs = [
            (plant.CalcMassMatrix(c1), merged.CalcMassMatrix(c2)),
            (plant.CalcBiasTerm(c1), merged.CalcBiasTerm(c2)),
            (plant.CalcGravityGeneralizedForces(c1),
             merged.CalcGravityGeneralizedForces(c2)),
            (plant.CalcJacobianSpatialVelocity(c1, kv, frame, z, W1, W1),
             merged.CalcJacobianSpatialVelocity(c2, kv, merged_frame, z,
                                                W2, W2)),
            (frame.CalcPoseInWorld(c1).GetAsMatrix4(),
             merged_frame.CalcPoseInWorld(c2).GetAsMatrix4()),
            (plant.CalcBiasSpatialAcceleration(c1, kv, frame, z, W1, W1)
             .get_coeffs(),
             merged.CalcBiasSpatialAcceleration(c2, kv, merged_frame, z, W2,
                                                W2).get_coeffs()),
        ]
        for original, copy in pairs:
            np.testing.assert_allclose(copy, original, rtol=0, atol=1e-12)
    damping = [merged.get_joint(i).default_damping()
               for i in merged.GetJointIndices()]
    expected = [plant.GetJointByName(f"fr3_joint{k}").default_damping()
                for k in range(1, 8)]
    assert damping == expected


def test_weld_merged_plant_refuses_an_unfinalized_plant():
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    with pytest.raises(ValueError, match="plant: must be a finalized"):
        robot.MakeWeldMergedPlant(plant, plant.world_frame())


def test_weld_merged_plant_refuses_a_frame_of_another_plant():
    plant = robot.MakeFr3Plant()
    with pytest.raises(ValueError, match="frame: must be a frame of plant"):
        robot.MakeWeldMergedPlant(plant, "tcp")
    with pytest.raises(ValueError, match="frame: must be a frame of plant"):
        robot.MakeWeldMergedPlant(robot.MakeFr3Plant(with_tool=False),
                                  robot.GetTcpFrame(plant))
