"""ROS 2 bags written with rosbags' own writer (sqlite3 or mcap), as
``ros2 bag record`` of franka_ros2's topics would leave them."""

from __future__ import annotations

import numpy as np

JOINT_STATES = "/franka_robot_state_broadcaster/measured_joint_states"
WRENCH = "/franka_robot_state_broadcaster/external_wrench_in_base_frame"
EXTERNAL = "/franka_robot_state_broadcaster/external_joint_torques"


def write_bag(path, t, q, *, dq=None, tau=None, wrench=None, tau_ext=None,
              storage="sqlite3", names=None, topics=None, origin_ns=1_700_000_000_000_000_000,
              wrench_type="geometry_msgs/msg/WrenchStamped"):
    """Writes the arrays as JointState / WrenchStamped messages stamped
    ``origin_ns + t`` (header stamps and bag times). ``names``: the joint
    names of each JointState (default fr3_joint1..7 plus the two fingers,
    in a shuffled order); ``topics`` overrides the topic names."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    JointState = types["sensor_msgs/msg/JointState"]
    Header = types["std_msgs/msg/Header"]
    Time = types["builtin_interfaces/msg/Time"]
    topics = {"joint_states": JOINT_STATES, "wrench": WRENCH,
              "external": EXTERNAL, **(topics or {})}
    if names is None:
        names = ["fr3_joint3", "fr3_joint1", "fr3_finger_joint1", "fr3_joint2",
                 "fr3_joint7", "fr3_joint4", "fr3_joint6", "fr3_joint5",
                 "fr3_finger_joint2"]
    order = []
    for name in names:
        digits = [c for c in name if c.isdigit()]
        order.append(int(digits[-1]) - 1 if "finger" not in name and digits
                     else None)
    plugin = StoragePlugin.MCAP if storage == "mcap" else \
        StoragePlugin.SQLITE3

    def pick(row):
        return np.array([row[j] if j is not None and j < 7 else 0.0
                         for j in order], dtype=np.float64)

    def header(stamp):
        return Header(stamp=Time(sec=int(stamp // 1_000_000_000),
                                 nanosec=int(stamp % 1_000_000_000)),
                      frame_id="fr3_link0")

    stamps = origin_ns + np.round(np.asarray(t) * 1e9).astype(np.int64)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        joints = writer.add_connection(topics["joint_states"],
                                       JointState.__msgtype__, typestore=store)
        conn_w = conn_e = None
        if wrench is not None:
            conn_w = writer.add_connection(topics["wrench"], wrench_type,
                                           typestore=store)
        if tau_ext is not None:
            conn_e = writer.add_connection(topics["external"],
                                           JointState.__msgtype__,
                                           typestore=store)
        empty = np.array([], dtype=np.float64)
        for k, stamp in enumerate(stamps):
            msg = JointState(
                header=header(stamp), name=list(names), position=pick(q[k]),
                velocity=empty if dq is None else pick(dq[k]),
                effort=empty if tau is None else pick(tau[k]))
            writer.write(joints, int(stamp), store.serialize_cdr(
                msg, JointState.__msgtype__))
            if conn_w is not None:
                W = types[wrench_type]
                if wrench_type == "geometry_msgs/msg/WrenchStamped":
                    V = types["geometry_msgs/msg/Vector3"]
                    Wr = types["geometry_msgs/msg/Wrench"]
                    m = W(header=header(stamp), wrench=Wr(
                        force=V(*map(float, wrench[k, :3])),
                        torque=V(*map(float, wrench[k, 3:]))))
                else:
                    m = W(header=header(stamp), name=list(names),
                          position=pick(q[k]), velocity=empty, effort=empty)
                writer.write(conn_w, int(stamp),
                             store.serialize_cdr(m, wrench_type))
            if conn_e is not None:
                m = JointState(header=header(stamp), name=list(names),
                               position=empty, velocity=empty,
                               effort=pick(tau_ext[k]))
                writer.write(conn_e, int(stamp), store.serialize_cdr(
                    m, JointState.__msgtype__))
    return path
