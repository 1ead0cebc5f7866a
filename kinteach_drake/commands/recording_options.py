"""The options ``kinteach inspect`` and ``kinteach optimize`` share: how a
recording is read (CSV time unit, ROS 2 bag topics) and the contact
detection settings, so that ``optimize`` finds exactly the transitions that
``inspect`` prints with the same flags; and the check of a recording to be
written (``kinteach teach``, ``kinteach robot teach|execute``)."""

from __future__ import annotations

import argparse
import pathlib

from kinteach_drake.errors import as_option_error

# ContactDetectionOptions field -> (flag, argparse keywords). Settings whose
# default follows the data are left out of the namespace unless given
# (argparse.SUPPRESS), so that the help states the rule, not "None".
_DETECTION_FLAGS = {
    "source": ("--source", dict(
        choices=("auto", "wrench", "external", "torque"),
        help="signal to detect contacts from: the recorded wrench, the "
             "robot's external-torque estimate (tau_ext, libfranka's "
             "tau_ext_hat_filtered), or our estimate from the measured "
             "torques (torque); auto: the first of these recorded "
             "(default: auto)")),
    "initial_state": ("--initial-state", dict(
        choices=("free", "contact", "auto"),
        help="whether the recording starts in free motion or in contact "
             "(default: free)")),
    "cutoff_hz": ("--cutoff-hz", dict(
        type=float, metavar="HZ",
        help="low-pass cutoff before differentiation, Hz (default: "
             "min(20 Hz, half the Nyquist frequency))")),
    "timing_cutoff_hz": ("--timing-cutoff-hz", dict(
        type=float, metavar="HZ",
        help="cutoff of the filter that times a transition, Hz (default: "
             "min(50 Hz, 0.8 × the Nyquist frequency))")),
    "velocity_cutoff_hz": ("--velocity-cutoff-hz", dict(
        type=float, metavar="HZ",
        help="torque source: low-pass of the measured joint velocities "
             "before they are differentiated, Hz (default: the timing "
             "cutoff)")),
    "rate_threshold": ("--rate-threshold", dict(
        type=float, metavar="N/s",
        help="wrench: minimum peak of the force rate of a rate event, "
             "which times the transitions of a clean recording (default: "
             "5 N/s per Hz of cutoff, or 1.5 × the rate's noise level, "
             "median + 1.4826·MAD, if higher)")),
    "force_threshold": ("--force-threshold", dict(
        type=float, metavar="N",
        help="wrench: the level threshold — a contact is where the force "
             "level departs from the free-motion level by more than this "
             "and ends back within half of it (default: 2 N, or 5 σ of the "
             "noise of a level change if higher)")),
    "torque_rate_threshold": ("--torque-rate-threshold", dict(
        type=float, metavar="N·m/s",
        help="joint torques: minimum peak of the external torque rate of "
             "a rate event (default: 1 N·m/s per Hz of cutoff, or 1.5 × the "
             "rate's noise level if higher)")),
    "torque_threshold": ("--torque-threshold", dict(
        type=float, metavar="N·m",
        help="joint torques: the level threshold of the external torque "
             "(default: 5 N·m, or 5 σ of the noise of a level change if "
             "higher)")),
    "torque_model": ("--torque-model", dict(
        choices=("inverse_dynamics", "gravity", "none"),
        help="torque source: the model torques subtracted from the "
             "measured ones (default: inverse_dynamics)")),
    "min_separation": ("--min-separation", dict(
        type=float, metavar="S",
        help="rate peaks closer than this are one event, and a departure "
             "from the free-motion level shorter than this (or the level "
             "window) is no contact, s (default: max(0.05 s, 3 "
             "samples))")),
    "level_window": ("--level-window", dict(
        type=float, metavar="S",
        help="window over which the level is averaged (a departure, a "
             "return, either side of a rate event), s (default: max(0.05 s, "
             "5 samples))")),
    "noise_factor": ("--noise-factor", dict(
        type=float, metavar="K",
        help="the rate threshold is at least K × the rate's noise level "
             "(default: 1.5)")),
    "liftoff_fraction": ("--liftoff-fraction", dict(
        type=float, metavar="F",
        help="a contact ends within this fraction of its median level of "
             "the free-motion level, if more than half the level threshold "
             "(a drifting offset) (default: 0.25)")),
}
OPTION_OF = {field: flag for field, (flag, _) in _DETECTION_FLAGS.items()}
# The bag topics (record.bag's defaults are franka_ros2's).
_TOPIC_FLAGS = {
    "joint_states_topic": ("--joint-states-topic", "sensor_msgs/JointState "
                           "topic of q, dq, tau_J"),
    "wrench_topic": ("--wrench-topic", "geometry_msgs/WrenchStamped topic of "
                     "the external wrench in the base frame ('none' to "
                     "ignore it)"),
    "external_torque_topic": ("--external-torque-topic",
                              "sensor_msgs/JointState topic of the external "
                              "joint torques (effort; 'none' to ignore it)"),
}


def add_recording_arguments(parser, *, what: str = "recording"):
    """The positional RECORDING and how it is read: ``--time-unit`` for a
    CSV, the topic flags for a ROS 2 bag."""
    from kinteach_drake.record import BAG_TOPICS

    parser.add_argument("recording",
                        help=f"{what}: .npz (ours), .csv (ours or "
                             "libfranka / franka_ros column names) or a "
                             "ROS 2 bag folder (sqlite3 or mcap)")
    parser.add_argument("--time-unit", choices=("auto", "s", "ns"),
                        default="auto",
                        help="unit of a CSV's time column (auto: ns for "
                             "integer stamps whose median step exceeds "
                             "1000, else s)")
    for field, (flag, text) in _TOPIC_FLAGS.items():
        parser.add_argument(flag, default=argparse.SUPPRESS, metavar="TOPIC",
                            help=f"ROS 2 bag: {text} (default: "
                                 f"{BAG_TOPICS[field]})")


def add_detection_arguments(parser):
    """The contact-detection flags (one per ContactDetectionOptions
    field); a flag left out follows the data."""
    group = parser.add_argument_group(
        "contact detection (the same flags on inspect and optimize)")
    for flag, keywords in _DETECTION_FLAGS.values():
        group.add_argument(flag, default=argparse.SUPPRESS, **keywords)


def load_recording(args, path=None, *, argument=None):
    """The Demonstration at ``path`` (default ``args.recording``) read with
    the options of ``args``. ``argument`` names the flag the path came from
    in messages (e.g. ``--contacts-from``)."""
    from kinteach_drake.record import load_demonstration

    path = args.recording if path is None else path
    topics = {field: getattr(args, field) for field in _TOPIC_FLAGS
              if hasattr(args, field)}
    try:
        return load_demonstration(path, time_unit=args.time_unit, **topics)
    except ValueError as error:
        error = as_option_error(error, {f: flag for f, (flag, _) in
                                        _TOPIC_FLAGS.items()}
                                | {"time_unit": "--time-unit"})
        if argument is not None:
            raise ValueError(f"{argument}: {error}") from None
        raise error from None


def detection_options(args):
    """The ContactDetectionOptions of the flags in ``args``; a bad value is
    a ValueError naming its flag."""
    from kinteach_drake.record import ContactDetectionOptions

    given = {field: getattr(args, field) for field in _DETECTION_FLAGS
             if hasattr(args, field)}
    try:
        return ContactDetectionOptions(**given)
    except ValueError as error:
        raise as_option_error(error, OPTION_OF) from None


def detect(demo, options):
    """(DetectionSignals, detected transitions) of ``demo`` with
    ``options``, or (None, ()) when it has nothing to detect from; errors
    name the flags."""
    from kinteach_drake.record import detect_contacts, detection_signals

    if demo.wrench is None and demo.tau is None and demo.tau_ext is None:
        return None, ()
    try:
        signals = detection_signals(demo, options)
        return signals, detect_contacts(demo, options=options,
                                        signals=signals)
    except ValueError as error:
        error = as_option_error(error, OPTION_OF)
        message = str(error)
        flag = message.split(":", 1)[0]
        if "Nyquist" in message and flag in OPTION_OF.values():
            message += (f"; give a lower {flag}, or leave it out to follow "
                        "the sampling rate")
        raise ValueError(message) from None


def recording_output(path, *, argument: str = "--out") -> pathlib.Path:
    """The path of a recording to write, checked before anything runs: it
    must end in .npz or .csv and its folder must exist (ValueError naming
    ``argument``)."""
    out = pathlib.Path(path)
    if out.suffix not in (".npz", ".csv"):
        raise ValueError(f"{argument}: the recording must end in .npz or "
                         f".csv, got {out.name!r}")
    if not out.parent.is_dir():
        raise ValueError(f"{argument}: folder {out.parent} does not exist")
    return out
