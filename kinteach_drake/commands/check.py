"""``kinteach check TRAJECTORY.csv``: the independent check of a 1 kHz joint
command stream against the FR3's limits, as the robot checks it (finite
differences of the commanded positions; torques from the plant's inverse
dynamics). Prints the worst ratio per quantity and joint with its time;
exit code 1 when any ratio exceeds 1 (no tolerance), 0 otherwise.

Contacts (their times in the stream and normals) and the contact-speed
limit come from the ``summary.json`` that ``kinteach optimize`` wrote
beside the trajectory (``--summary`` to name another).

The limit options here are shared with ``kinteach optimize``.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from kinteach_drake.errors import as_option_error

LIMIT_OPTION_OF = {"velocity": "--velocity-limits",
                   "torque": "--torque-limits",
                   "contact_speed": "--contact-speed",
                   "contact_neighbors": "--contact-neighbors",
                   "tcp_speed": "--tcp-speed",
                   "limits": "--limits"}


def add_limit_arguments(parser, *, contact=True):
    """The limit options of ``optimize`` and ``check``: the preset and the
    per-value overrides."""
    parser.add_argument("--limits", choices=("fr3", "paper"), default="fr3",
                        help="limit set: fr3 = everything the FR3 model "
                             "holds (position, position-dependent velocity, "
                             "acceleration, jerk, torque, torque rate); "
                             "paper = q̇_max and τ_max of §VI-C")
    parser.add_argument("--velocity-limits", type=float, nargs=7,
                        default=None, metavar="RAD_S",
                        help="override q̇_max of joints 1..7, rad/s")
    parser.add_argument("--torque-limits", type=float, nargs=7,
                        default=None, metavar="NM",
                        help="override τ_max of joints 1..7, N·m")
    parser.add_argument("--tcp-speed", type=float, default=None,
                        metavar="M_S",
                        help="cap on the TCP speed, m/s (default: none)")
    if contact:
        parser.add_argument("--contact-speed", type=float, default=None,
                            metavar="M_S",
                            help="ζ̇_max: TCP speed along the surface normal "
                                 "allowed at each contact, m/s (default: no "
                                 "contact limit)")
        parser.add_argument("--contact-limit-at",
                            choices=("all", "touchdowns"), default="all",
                            help="where the contact limit (eq. 15) holds: "
                                 "at every contact transition (the paper's "
                                 "reading) or at touch-downs only")


def limits_from_args(args, **fields):
    """The TOPPLimits of the limit options (and ``fields``); a bad value is a
    ValueError naming its option."""
    from kinteach_drake import plan

    overrides = dict(fields)
    if args.velocity_limits is not None:
        overrides["velocity"] = args.velocity_limits
    if args.torque_limits is not None:
        overrides["torque"] = args.torque_limits
    if args.tcp_speed is not None:
        overrides["tcp_speed"] = args.tcp_speed
    if getattr(args, "contact_speed", None) is not None:
        overrides.setdefault("contact_speed", args.contact_speed)
    if getattr(args, "contact_limit_at", None) is not None:
        overrides.setdefault("contact_limit_at", args.contact_limit_at)
    try:
        return plan.TOPPLimits.preset(args.limits, **overrides)
    except ValueError as error:
        raise as_option_error(error, LIMIT_OPTION_OF) from None


def configure_parser(parser):
    parser.add_argument("trajectory",
                        help="trajectory CSV (t, q1..q7, ...; kinteach "
                             "optimize writes one); only t and q are used")
    add_limit_arguments(parser)
    parser.add_argument("--summary", default=None, metavar="FILE",
                        help="summary.json of kinteach optimize, for the "
                             "contacts and their speed limit (default: the "
                             "one beside the trajectory, if any)")


def contacts_from_summary(summary, filename):
    """(StreamContacts, contact speed limit or None, contact_limit_at) of a
    summary.json written by ``kinteach optimize``."""
    from kinteach_drake import execute

    contacts = []
    try:
        for entry in summary.get("contacts", []):
            contacts.append(execute.StreamContact(
                float(entry["trajectory_time_s"]),
                None if entry.get("normal") is None
                else np.array(entry["normal"], dtype=float),
                entry["kind"]))
        limits = summary.get("limits", {})
        speed = limits.get("contact_speed_mps")
        return contacts, (None if speed is None else float(speed)), \
            limits.get("contact_limit_at", "all")
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f"--summary: {filename} is not a summary.json of "
                         f"kinteach optimize ({error})") from None


def run(args):
    from kinteach_drake import execute
    from kinteach_drake.plan import load_trajectory_csv

    path = pathlib.Path(args.trajectory)
    trajectory = load_trajectory_csv(path)
    summary_file = pathlib.Path(args.summary) if args.summary else \
        path.parent / "summary.json"
    contacts, speed, where = [], None, "all"
    source = "none"
    if args.summary or summary_file.is_file():
        if not summary_file.is_file():
            raise ValueError(f"--summary: {summary_file}: no such file")
        try:
            summary = json.loads(summary_file.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ValueError(f"--summary: {summary_file} is not JSON") \
                from None
        if not isinstance(summary, dict):
            raise ValueError(f"--summary: {summary_file} is not a "
                             f"summary.json of kinteach optimize")
        contacts, speed, where = contacts_from_summary(summary, summary_file)
        source = str(summary_file)
    fields = {}
    if args.contact_speed is None and speed is not None:
        fields["contact_speed"] = speed
    if args.contact_limit_at == "all" and where != "all":
        fields["contact_limit_at"] = where
    limits = limits_from_args(args, **fields)
    try:
        result = execute.check_trajectory(trajectory, limits,
                                          contacts=contacts)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    print(f"kinteach check: {path} ({result.samples} commands at "
          f"{1 / result.period:.0f} Hz, {args.limits} limits; contacts: "
          f"{len(contacts)} from {source}); |value|/limit per joint:")
    print(result.table())
    if result.passed:
        print(f"every ratio ≤ 1 (worst {result.worst:.4f})")
        return 0
    name, joint, ratio, time = result.violations()[0]
    who = "contact" if name == "contact_speed" else "joint"
    print(f"VIOLATED: {len(result.violations())} limit(s) exceeded; worst "
          f"{name} of {who} {joint}: {ratio:.4f} × the limit at t = "
          f"{time:.3f} s")
    return 1
