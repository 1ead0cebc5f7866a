"""ROS 2 bags (``ros2 bag record``, sqlite3 or mcap storage) as
Demonstrations, read with the ``rosbags`` package (pure Python, no ROS
installation; ``pip install kinteach-drake[ros]``).

What is read, with franka_ros2's topics as defaults (``BAG_TOPICS``; the
franka_robot_state_broadcaster publishes them, a namespaced copy such as
``/fr3/franka_robot_state_broadcaster/...`` is found too):

- joint states, ``sensor_msgs/msg/JointState``
  (``/franka_robot_state_broadcaster/measured_joint_states``, else
  ``/joint_states``): ``position`` → q, ``velocity`` → dq and ``effort`` →
  tau (τ_J) when they hold a value for every joint;
- the external wrench in the base frame, ``geometry_msgs/msg/WrenchStamped``
  (``.../external_wrench_in_base_frame``; libfranka's O_F_ext_hat_K) →
  wrench, optional;
- the external joint torques, ``sensor_msgs/msg/JointState`` ``effort``
  (``.../external_joint_torques``; libfranka's tau_ext_hat_filtered) →
  tau_ext, optional.

Joints are matched by name, ``fr3_joint1..7`` or ``panda_joint1..7`` (any
prefix, e.g. ``left_fr3_joint3``), in any order; other joints (the
gripper's fingers) are ignored. Time is the header stamp (ns), re-zeroed at
the first joint-state sample (``meta["time_origin_ns"]``); the wrench and
external torques are interpolated linearly onto the joint-state stamps.
Exact duplicate joint-state messages are dropped with a warning.
"""

from __future__ import annotations

import pathlib
import re
import warnings

import numpy as np

from kinteach_drake.robot import NUM_JOINTS

BAG_TOPICS = {
    "joint_states_topic":
        "/franka_robot_state_broadcaster/measured_joint_states",
    "wrench_topic":
        "/franka_robot_state_broadcaster/external_wrench_in_base_frame",
    "external_torque_topic":
        "/franka_robot_state_broadcaster/external_joint_torques",
}
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
# The joint-state topic tried when the default one is not in the bag.
_FALLBACK_JOINT_STATES = "/joint_states"
_JOINT_NAME = re.compile(r"(?:^|[_/])(?:fr3|panda)_joint([1-7])$")


def is_bag(path) -> bool:
    """Whether ``path`` is a ROS 2 bag: a folder with a metadata.yaml, or
    an .mcap / .db3 file inside one."""
    path = pathlib.Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in (".mcap", ".db3") and \
        (path.parent / "metadata.yaml").is_file()


def _choose(topics, name, field, given, expected_type, *, required):
    """The topic to read for ``field``: ``given`` (None: the default, or
    a namespaced copy of it), checked for its type; None when an optional
    default topic is absent."""
    flag = field
    if given is not None and given.lower() == "none":
        if required:
            raise ValueError(f"{flag}: the joint states cannot be left out")
        return None
    if given is None:
        default = BAG_TOPICS[field]
        tail = default.lstrip("/")
        candidates = [default] + sorted(
            t for t in topics if t != default and t.endswith("/" + tail))
        if field == "joint_states_topic":
            candidates.append(_FALLBACK_JOINT_STATES)
        chosen = next((t for t in candidates if t in topics), None)
        if chosen is None:
            if not required:
                return None
            raise ValueError(
                f"{flag}: {name} has no topic {default} (nor "
                f"{_FALLBACK_JOINT_STATES}); its topics are "
                f"{_topic_list(topics)}; name the joint states with "
                f"{flag}")
    else:
        chosen = given
        if chosen not in topics:
            raise ValueError(
                f"{flag}: {name} has no topic {chosen}; its topics are "
                f"{_topic_list(topics)}")
    msgtype = topics[chosen].msgtype
    if msgtype != expected_type:
        raise ValueError(
            f"{flag}: topic {chosen} of {name} is a {msgtype}, expected a "
            f"{expected_type}")
    if topics[chosen].msgcount == 0:
        raise ValueError(f"{flag}: topic {chosen} of {name} has no messages")
    return chosen


def _topic_list(topics) -> str:
    if not topics:
        return "none (the bag is empty)"
    return ", ".join(f"{t} ({info.msgtype})" for t, info in
                     sorted(topics.items()))


def _joint_order(names, topic, flag):
    """Index of joints 1..7 in a JointState's ``names``."""
    order = [None] * NUM_JOINTS
    for i, name in enumerate(names):
        match = _JOINT_NAME.search(str(name))
        if match:
            j = int(match[1]) - 1
            if order[j] is not None:
                raise ValueError(
                    f"{flag}: topic {topic} names joint {j + 1} twice "
                    f"({names[order[j]]!r}, {name!r})")
            order[j] = i
    missing = [j + 1 for j, i in enumerate(order) if i is None]
    if missing:
        shown = ", ".join(repr(str(n)) for n in list(names)[:10]) or "none"
        raise ValueError(
            f"{flag}: the joint names of topic {topic} ({shown}) do not "
            f"name joint{'s' if len(missing) > 1 else ''} "
            f"{', '.join(map(str, missing))} of the arm; expected "
            "fr3_joint1..7 or panda_joint1..7")
    return order


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + \
        int(msg.header.stamp.nanosec)


def _read_joint_states(reader, connections, topic, flag, *,
                       positions=True):
    """(stamps ns, q, dq or None, effort or None) of a JointState topic
    (``positions``: required; else q may be None)."""
    stamps, rows = [], {"position": [], "velocity": [], "effort": []}
    orders = {}
    for connection, _, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, connection.msgtype)
        names = tuple(msg.name)
        if names not in orders:
            orders[names] = _joint_order(names, topic, flag)
        order = orders[names]
        stamps.append(_stamp(msg))
        for field in rows:
            values = np.asarray(getattr(msg, field), dtype=float)
            rows[field].append(values[order] if values.size == len(names)
                               and values.size else None)
    stamps = np.array(stamps, dtype=np.int64)
    arrays = {}
    for field, values in rows.items():
        present = [v is not None for v in values]
        if all(present):
            arrays[field] = np.array(values)
        elif field == "position" and positions:
            raise ValueError(
                f"{flag}: message {present.index(False)} of topic {topic} "
                "does not have one position per joint name; every joint "
                "state needs them")
        else:
            arrays[field] = None
    return stamps, arrays["position"], arrays["velocity"], arrays["effort"]


def _read_wrenches(reader, connections):
    stamps, rows = [], []
    for connection, _, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, connection.msgtype)
        stamps.append(_stamp(msg))
        f, m = msg.wrench.force, msg.wrench.torque
        rows.append([f.x, f.y, f.z, m.x, m.y, m.z])
    return np.array(stamps, dtype=np.int64), np.array(rows, dtype=float)


def _onto(stamps, values, target, topic, flag):
    """``values`` (stamped ``stamps``) interpolated linearly onto the
    ``target`` stamps (ns)."""
    order = np.argsort(stamps, kind="stable")
    stamps, values = stamps[order], values[order]
    keep = np.append(np.diff(stamps) > 0, True)  # last of equal stamps
    stamps, values = stamps[keep], values[keep]
    if stamps[-1] < target[0] or stamps[0] > target[-1]:
        raise ValueError(
            f"{flag}: the header stamps of topic {topic} do not overlap "
            "those of the joint states; they must come from the same clock")
    x = (target - target[0]).astype(float)
    xp = (stamps - target[0]).astype(float)
    return np.column_stack([np.interp(x, xp, values[:, j])
                            for j in range(values.shape[1])])


def read_bag(path, *, joint_states_topic: str | None = None,
             wrench_topic: str | None = None,
             external_torque_topic: str | None = None):
    """The Demonstration recorded in the ROS 2 bag at ``path`` (a bag
    folder, or its .mcap/.db3 file). Topic arguments: None for the default
    (``BAG_TOPICS``), a topic name, or "none" to leave an optional channel
    out. Raises a one-line ValueError naming the argument for a missing
    topic, a wrong message type, joint names that are not the FR3's (or
    Panda's), an empty bag, or samples the Demonstration refuses."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
    except ImportError:  # pragma: no cover - the [ros] extra
        raise ValueError(
            f"{path}: reading ROS 2 bags needs the rosbags package; pip "
            "install 'kinteach-drake[ros]'") from None
    from kinteach_drake.record.demonstration import Demonstration

    path = pathlib.Path(path)
    folder = path if path.is_dir() else path.parent
    name = folder.name
    if not (folder / "metadata.yaml").is_file():
        raise ValueError(f"{path}: not a ROS 2 bag (no metadata.yaml)")
    try:
        reader = AnyReader([folder])
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as error:
        text = str(error).strip()
        raise ValueError(
            f"{path}: cannot read it as a ROS 2 bag "
            f"({text.splitlines()[0] if text else type(error).__name__})"
        ) from None
    try:
        topics = reader.topics
        joint_topic = _choose(topics, name, "joint_states_topic",
                              joint_states_topic, JOINT_STATE_TYPE,
                              required=True)
        chosen_wrench = _choose(topics, name, "wrench_topic", wrench_topic,
                                WRENCH_TYPE, required=False)
        chosen_ext = _choose(topics, name, "external_torque_topic",
                             external_torque_topic, JOINT_STATE_TYPE,
                             required=False)

        def connections(topic):
            return [c for c in reader.connections if c.topic == topic]

        try:
            stamps, q, dq, tau = _read_joint_states(
                reader, connections(joint_topic), joint_topic,
                "joint_states_topic")
            wrench = tau_ext = None
            if chosen_wrench is not None:
                w_stamps, w = _read_wrenches(reader,
                                             connections(chosen_wrench))
            if chosen_ext is not None:
                e_stamps, _, _, e = _read_joint_states(
                    reader, connections(chosen_ext), chosen_ext,
                    "external_torque_topic", positions=False)
                if e is None:
                    raise ValueError(
                        f"external_torque_topic: topic {chosen_ext} has no "
                        "effort per joint")
        except AnyReaderError as error:
            raise ValueError(
                f"{path}: cannot decode a message ({error})") from None
    finally:
        reader.close()
    if np.all(stamps == 0):
        raise ValueError(
            f"joint_states_topic: the header stamps of topic {joint_topic} "
            "are all zero; the recorder must stamp its messages")
    order = np.argsort(stamps, kind="stable")
    stamps, q = stamps[order], q[order]
    dq = None if dq is None else dq[order]
    tau = None if tau is None else tau[order]
    blocks = [b for b in (q, dq, tau) if b is not None]
    same = (np.diff(stamps) == 0) & np.all(
        np.hstack(blocks)[1:] == np.hstack(blocks)[:-1], axis=1)
    if same.any():
        keep = np.concatenate([[True], ~same])
        warnings.warn(
            f"{name}: dropped {int(same.sum())} exact duplicate joint-state "
            f"messages of {joint_topic}", stacklevel=2)
        stamps, q = stamps[keep], q[keep]
        dq = None if dq is None else dq[keep]
        tau = None if tau is None else tau[keep]
    if chosen_wrench is not None:
        wrench = _onto(w_stamps, w, stamps, chosen_wrench, "wrench_topic")
    if chosen_ext is not None:
        tau_ext = _onto(e_stamps, e, stamps, chosen_ext,
                        "external_torque_topic")
    t = (stamps - stamps[0]).astype(float) * 1e-9
    meta = {"source": name, "time_origin_ns": int(stamps[0]),
            "topics": {"joint_states": joint_topic, "wrench": chosen_wrench,
                       "external_torques": chosen_ext}}
    try:
        return Demonstration.from_arrays(t, q, dq=dq, tau=tau, wrench=wrench,
                                         tau_ext=tau_ext, meta=meta)
    except ValueError as error:
        raise ValueError(f"{name} ({joint_topic}): {error}") from None
