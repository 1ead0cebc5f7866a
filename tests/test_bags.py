"""ROS 2 bags (sqlite3 and mcap, written by rosbags' own writer) read as
Demonstrations and through ``kinteach inspect`` / ``optimize``: joints
matched by name, header-stamp time, franka_ros2's topics by default."""

import json

import numpy as np
import pytest
import real_like
from ros_bags import write_bag

from kinteach_drake.record import detect_contacts, load_demonstration


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """The real-like board log (20 Hz, as franka_ros2's convenience topics
    can be published) with two presses."""
    columns, truth = real_like.board_log(3, rate_hz=20.0,
                                         presses=(8.0, 15.0))
    t = columns["time"]
    q = np.column_stack([columns[f"q_{j}"] for j in range(7)])
    wrench = np.column_stack([columns[f"O_F_ext_hat_K_{j}"]
                              for j in range(6)])
    return t, q, wrench, truth


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_holds_the_arrays(storage, board, tmp_path):
    t, q, wrench, _ = board
    tau_ext = np.tile(np.arange(7.0), (t.size, 1))
    path = write_bag(tmp_path / "bag", t, q, dq=np.gradient(q, t, axis=0),
                     wrench=wrench, tau_ext=tau_ext, storage=storage)
    demo = load_demonstration(path)
    # Joints matched by name (shuffled, with the fingers), time from the
    # header stamps (ns, re-zeroed).
    np.testing.assert_array_equal(demo.q, q)
    np.testing.assert_allclose(demo.t, t - t[0], atol=1e-9)
    np.testing.assert_array_equal(demo.wrench, wrench)
    np.testing.assert_array_equal(demo.tau_ext, tau_ext)
    assert demo.tau is None  # effort left empty
    assert demo.meta["time_origin_ns"] == 1_700_000_000_000_000_000


def test_namespaced_topics_panda_names_and_interpolated_wrench(board,
                                                               tmp_path):
    t, q, wrench, truth = board
    names = [f"panda_joint{j}" for j in range(1, 8)]
    ns = "/panda/franka_robot_state_broadcaster/"
    path = write_bag(tmp_path / "bag", t, q, wrench=wrench, names=names,
                     topics={"joint_states": ns + "measured_joint_states",
                             "wrench": ns + "external_wrench_in_base_frame"})
    demo = load_demonstration(path)
    np.testing.assert_array_equal(demo.q, q)
    found = detect_contacts(demo)
    assert [c.kind for c in found] == ["touchdown", "liftoff"] * 2
    for c, truth_t in zip(found[::2], truth["touchdowns"]):
        assert abs(c.time - (truth_t - t[0])) <= 0.05


def test_cli_reads_a_bag(board, tmp_path, run_kinteach_in_process):
    t, q, wrench, _ = board
    path = write_bag(tmp_path / "bag", t, q, wrench=wrench, storage="mcap")
    code, out, err = run_kinteach_in_process("inspect", path)
    assert code == 0, err
    assert "topics    joint_states /franka_robot_state_broadcaster/" in out
    assert "detected contacts: 4" in out
    code, _, err = run_kinteach_in_process("optimize", path, "--out",
                                           tmp_path / "plan", "--points",
                                           "150")
    assert code == 0, err
    summary = json.loads((tmp_path / "plan" / "summary.json").read_text())
    assert len(summary["contacts"]) == 4
    assert summary["max_torque_ratio"] <= 1.005
