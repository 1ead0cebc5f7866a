"""The bad-input catalogue: every malformed input we know, across the Python
API and the ``kinteach`` command, and the error it must give.

Two tables, one parametrized test each:

* ``API_CASES`` — run in-process. Each must raise ``ValueError`` (or
  ``TOPPError`` where the input is well formed but cannot be met) whose
  one-line message matches ``match`` (it names the argument, or the file's
  line and column), without a numpy RuntimeWarning on the way, and leave no
  file in the output folder it was given.
* ``CLI_CASES`` — run as ``kinteach ...`` in-process through ``cli.main``
  (the ``run_kinteach_in_process`` fixture: exit code, and stdout/stderr
  captured at the file-descriptor level), from an empty working directory.
  Each must exit with code 2 and exactly one stderr line, ``kinteach:
  error: ...`` or argparse's ``kinteach COMMAND: error: ...``, matching
  ``match``; nothing on stdout, no traceback, and no file left in the output
  folder or the working directory. (tests/test_inspect_cli.py runs a bad
  input once through the installed command in a real process.)

``benchmarks/bad_input.py`` counts these tables for benchmarks/RESULTS.md.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import re
import warnings
from typing import Callable

import numpy as np
import pytest

from kinteach_drake import fileio, plan, record, robot, teach
from kinteach_drake.plan import (JointPath, PathContact, TOPPError, TOPPLimits,
                                 extract_path)
from kinteach_drake.record import (ContactDetectionOptions, Demonstration,
                                   load_demonstration)
from kinteach_drake.teach import (ImpactAwareComplianceController,
                                  ImpactAwareParams, damping)

Q0 = robot.FR3_READY_Q
NAN = float("nan")
INF = float("inf")


@dataclasses.dataclass(frozen=True)
class ApiCase:
    """``call(inputs, out)`` must raise ``error`` matching ``match``;
    ``inputs`` is an empty folder for input files, ``out`` an empty folder
    that must stay without files."""

    id: str
    family: str
    call: Callable[[pathlib.Path, pathlib.Path], object]
    match: str
    error: type = ValueError


@dataclasses.dataclass(frozen=True)
class CliCase:
    """``kinteach *argv(files, out)`` must exit 2 with one line matching
    ``match``; ``files`` holds the shared input files (see ``cli_files``),
    ``out`` is an existing empty folder that must stay without files."""

    id: str
    family: str
    argv: Callable[[dict, pathlib.Path], list]
    match: str


# -- inputs -----------------------------------------------------------------

def _demo(n=2000, rate=1000.0, wrench=False):
    """A smooth motion of the FR3 from its ready pose (n samples)."""
    t = np.arange(n) / rate
    ramp = (1 - np.cos(np.pi * t / t[-1])) / 2
    q = Q0 + ramp[:, None] * np.array([0.5, -0.3, 0.4, 0.4, -0.5, 0.3, 0.6])
    return Demonstration.from_arrays(
        t, q, wrench=np.zeros((n, 6)) if wrench else None)


@functools.lru_cache(maxsize=None)
def _path(with_contact=False) -> JointPath:
    """60 knots of that motion; optionally a touch-down (normal +z) at the
    middle knot."""
    q = _demo().q[::33][:60]
    found = [PathContact(index=30, s=0.0, kind="touchdown",
                         normal=np.array([0.0, 0.0, 1.0]))] \
        if with_contact else []
    return JointPath.from_knots(q, contacts=found)


@functools.lru_cache(maxsize=None)
def _plant():
    return robot.MakeFr3Plant(with_tool=True)


def _arrays(n=10):
    return np.arange(n) * 1e-3, np.tile(Q0, (n, 1))


def _set(array, index, value):
    array = np.array(array, dtype=float)
    array[index] = value
    return array


HEADER = ["t"] + [f"q{i}" for i in range(1, 8)]


def _rows(n=8):
    return [[f"{k * 1e-3:.3f}"] + [repr(float(x)) for x in Q0]
            for k in range(n)]


def _edit(rows, line, column, value):
    """``rows`` with the cell at file ``line`` (header = line 1) and
    ``column`` (0 = t) replaced by ``value``."""
    rows = [list(r) for r in rows]
    rows[line - 2][column] = value
    return rows


def _csv_text(header=HEADER, rows=None, footer=()):
    rows = _rows() if rows is None else rows
    return "\n".join([",".join(header)] + [",".join(r) for r in rows] +
                     list(footer)) + "\n"


def _load(content, name="rec.csv", **kwargs):
    """A case: write ``content`` (str or bytes) to inputs/name and load it."""
    def call(inputs, out):
        path = inputs / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
        return load_demonstration(path, **kwargs)
    return call


TRAJ_HEADER = plan.CSV_COLUMNS


def _traj_text(header=TRAJ_HEADER, times=(0.0, 0.001, 0.002, 0.003)):
    rows = []
    for t in times:
        values = [t] + list(Q0) + [0.0] * 14
        rows.append(",".join(repr(float(v)) for v in values[:len(header)]))
    return ",".join(header) + "\n" + "\n".join(rows) + "\n"


def _load_traj(content):
    def call(inputs, out):
        path = inputs / "traj.csv"
        path.write_text(content)
        return plan.load_trajectory_csv(path)
    return call


def _a_file(inputs):
    path = inputs / "a-file.txt"
    path.write_text("not a folder\n")
    return path


class _NotJson:
    pass


def _h_factory(h):
    return lambda inputs, out: damping.ForceProfile.from_function(h)


def _operator(**kwargs):
    def call(inputs, out):
        args = dict(kwargs)
        script = args.pop("script", [teach.Phase("press")])
        participant = args.pop("participant", teach.Participant())
        return teach.SimulatedOperator(_plant(), script, participant,
                                          **args)
    return call


def _params(**kwargs):
    return lambda inputs, out: ImpactAwareParams(**kwargs).validated()


def _closed_loop(**kwargs):
    args = dict(zeta=0.01, zeta_dot=-0.1, rho=2.0, p_ths=0.1, v_ths=-0.002,
                profile=damping.PROFILES["h5"])
    args.update(kwargs)
    return lambda inputs, out: damping.closed_loop_damping(**args)


def _solve(path_with_contact=False, **kwargs):
    limits = kwargs.pop("limits", None)

    def call(inputs, out):
        return plan.solve_topp(_path(path_with_contact),
                               limits=None if limits is None
                               else limits(), **kwargs)
    return call


def _check(q, limits=None, **kwargs):
    from kinteach_drake import execute
    return execute.check_command_stream(
        q, TOPPLimits.preset("fr3") if limits is None else limits, **kwargs)


def _stream_contact(*args):
    from kinteach_drake import execute
    return execute.StreamContact(*args)


# -- the Python API -----------------------------------------------------------

API_CASES = [
    # Demonstration.from_arrays
    ApiCase("arrays-inconsistent-lengths", "recording",
            lambda i, o: Demonstration.from_arrays(_arrays()[0],
                                                   _arrays()[1][:9]),
            r"^q: has 9 samples but t has 10"),
    ApiCase("arrays-dq-length", "recording",
            lambda i, o: Demonstration.from_arrays(*_arrays(),
                                                   dq=np.zeros((9, 7))),
            r"^dq: has 9 samples but t has 10"),
    ApiCase("arrays-six-joints", "recording",
            lambda i, o: Demonstration.from_arrays(_arrays()[0],
                                                   np.zeros((10, 6))),
            r"^q: expected shape \(N, 7\), got \(10, 6\)"),
    ApiCase("arrays-not-numbers", "recording",
            lambda i, o: Demonstration.from_arrays(_arrays()[0], "q"),
            r"^q: expected an array of numbers"),
    ApiCase("arrays-nan", "recording",
            lambda i, o: Demonstration.from_arrays(
                _arrays()[0], _set(_arrays()[1], (3, 2), NAN)),
            r"^sample index 3, column q3: value is nan"),
    ApiCase("arrays-inf-wrench", "recording",
            lambda i, o: Demonstration.from_arrays(
                *_arrays(), wrench=_set(np.zeros((10, 6)), (5, 2), INF)),
            r"^sample index 5, column fz: value is inf"),
    ApiCase("arrays-time-backwards", "recording",
            lambda i, o: Demonstration.from_arrays(
                _set(_arrays()[0], 4, 0.0025), _arrays()[1]),
            r"^sample index 4, column t: time goes backwards"),
    ApiCase("arrays-time-repeats", "recording",
            lambda i, o: Demonstration.from_arrays(
                _set(_arrays()[0], 4, 0.003),
                _set(_arrays()[1], (4, 0), 0.1)),
            r"^sample index 4, column t: time repeats"),
    ApiCase("arrays-three-samples", "recording",
            lambda i, o: Demonstration.from_arrays(*_arrays(3)),
            r"^t: a demonstration needs at least 4 samples, got 3"),
    ApiCase("arrays-empty", "recording",
            lambda i, o: Demonstration.from_arrays([], np.zeros((0, 7))),
            r"^t: a demonstration needs at least 4 samples, got 0"),
    ApiCase("arrays-joint-limit", "recording",
            lambda i, o: Demonstration.from_arrays(
                _arrays()[0], _set(_arrays()[1], (2, 3), 0.5)),
            r"^sample index 2, column q4: joint 4 is 0.5 rad, outside the "
            r"FR3 limits"),
    ApiCase("arrays-meta-not-dict", "recording",
            lambda i, o: Demonstration.from_arrays(*_arrays(), meta=[1]),
            r"^meta: expected a dict"),
    # load_demonstration (.csv / .npz)
    ApiCase("csv-missing-time-column", "recording file",
            _load(_csv_text(HEADER[1:], [r[1:] for r in _rows()])),
            r"^rec\.csv, line 1: missing time column"),
    ApiCase("csv-missing-q7-column", "recording file",
            _load(_csv_text(HEADER[:-1], [r[:-1] for r in _rows()])),
            r"^rec\.csv, line 1: wrong number of joint position columns: "
            r"found 'q1'.*'q6'"),
    ApiCase("csv-libfranka-six-joints", "recording file",
            _load(_csv_text(["time"] + [f"q_{j}" for j in range(6)],
                            [r[:-1] for r in _rows()])),
            r"^rec\.csv, line 1: wrong number of joint position columns"),
    ApiCase("csv-non-numeric-cell", "recording file",
            _load(_csv_text(rows=_edit(_rows(), 3, 2, "abc"))),
            r"^rec\.csv, line 3, column 'q2': 'abc' is not a number"),
    ApiCase("csv-empty-cell", "recording file",
            _load(_csv_text(rows=_edit(_rows(), 4, 5, ""))),
            r"^rec\.csv, line 4, column 'q5': empty cell"),
    ApiCase("csv-nan-cell", "recording file",
            _load(_csv_text(rows=_edit(_rows(), 5, 3, "nan"))),
            r"^rec\.csv, line 5, column 'q3': value is nan"),
    ApiCase("csv-time-backwards", "recording file",
            _load(_csv_text(rows=_edit(_rows(), 6, 0, "0.0025"))),
            r"^rec\.csv, line 6, column 't': time goes backwards"),
    ApiCase("csv-time-repeats-different-values", "recording file",
            _load(_csv_text(rows=_edit(_edit(_rows(), 6, 0, "0.003"),
                                       6, 1, "0.1"))),
            r"^rec\.csv, line 6, column 't': time repeats"),
    ApiCase("csv-three-samples", "recording file",
            _load(_csv_text(rows=_rows(3))),
            r"^t: a demonstration needs at least 4 samples, got 3"),
    ApiCase("csv-header-only", "recording file",
            _load(_csv_text(rows=[])),
            r"^t: a demonstration needs at least 4 samples, got 0"),
    ApiCase("csv-joint-outside-limits", "recording file",
            _load(_csv_text(rows=_edit(_rows(), 3, 4, "0.5"))),
            r"^rec\.csv, line 3, column 'q4': joint 4 is 0.5 rad, outside "
            r"the FR3 limits"),
    ApiCase("csv-short-row", "recording file",
            _load(_csv_text(rows=_rows()[:3] + [_rows()[3][:-1]] +
                            _rows()[4:])),
            r"^rec\.csv, line 5: expected 8 fields \(as in the header\), "
            r"found 7"),
    ApiCase("csv-empty-file", "recording file", _load(""),
            r"rec\.csv: the file is empty"),
    ApiCase("csv-binary-garbage", "recording file",
            _load(bytes(range(128, 256)) * 4),
            r"rec\.csv: not a text \(UTF-8\) CSV file"),
    ApiCase("csv-text-garbage", "recording file",
            _load("lorem ipsum dolor\nsit amet\n"),
            r"^rec\.csv, line 1: missing time column"),
    ApiCase("csv-nanoseconds-as-seconds", "recording file",
            _load(_csv_text(rows=[[str(k * 1_000_000)] + r[1:]
                                  for k, r in enumerate(_rows())]),
                  time_unit="s"),
            r"^rec\.csv: the median time step is 1e\+06 s; if the time "
            r"column is in nanoseconds, use time_unit='ns'"),
    ApiCase("csv-bad-contact-annotation", "recording file",
            _load(_csv_text(footer=["# kinteach contact {time: 1}"])),
            r"^rec\.csv, line 10: cannot read the contact annotation"),
    ApiCase("csv-time-unit-ms", "recording file",
            _load(_csv_text(), time_unit="ms"),
            r"^time_unit: expected 'auto', 's' or 'ns', got 'ms'"),
    ApiCase("missing-file", "recording file",
            lambda i, o: load_demonstration(i / "none.csv"),
            r"none\.csv: no such file"),
    ApiCase("unknown-suffix", "recording file", _load("t,q1\n", "rec.txt"),
            r"rec\.txt: unknown recording format '\.txt'"),
    ApiCase("npz-garbage", "recording file",
            _load(b"PK\x03\x04 not really a zip", "rec.npz"),
            r"rec\.npz: cannot read it as a \.npz recording"),
    ApiCase("npz-foreign", "recording file",
            lambda i, o: (np.savez(i / "foreign.npz", t=np.zeros(4)),
                          load_demonstration(i / "foreign.npz")),
            r"foreign\.npz: not a kinteach recording"),
    ApiCase("npz-time-unit-ns", "recording file",
            lambda i, o: load_demonstration(
                _demo(20).save(i / "rec.npz"), time_unit="ns"),
            r"^time_unit: rec\.npz is a \.npz recording"),
    # Demonstration.save
    ApiCase("save-unknown-suffix", "recording output",
            lambda i, o: _demo(20).save(o / "rec.mat"),
            r"^path: unknown recording format '\.mat'"),
    ApiCase("save-meta-not-json", "recording output",
            lambda i, o: Demonstration.from_arrays(
                *_arrays(), meta={"x": _NotJson()}).save(o / "rec.npz"),
            r"^meta: cannot be saved as JSON"),
    ApiCase("save-missing-folder", "recording output",
            lambda i, o: _demo(20).save(o / "missing" / "rec.csv"),
            r"folder .*missing does not exist"),
    # contacts
    ApiCase("add-contact-outside-recording", "contacts",
            lambda i, o: record.add_contact(_demo(20), 5.0, "touchdown"),
            r"^time: 5\.0 s is outside the recording"),
    ApiCase("add-contact-unknown-kind", "contacts",
            lambda i, o: record.add_contact(_demo(20), 0.002, "impact"),
            r"^kind: must be 'touchdown' or 'liftoff'"),
    ApiCase("add-contact-zero-normal", "contacts",
            lambda i, o: record.add_contact(_demo(20), 0.002, "touchdown",
                                              normal=(0, 0, 0)),
            r"^normal: must be non-zero"),
    ApiCase("remove-contact-none-annotated", "contacts",
            lambda i, o: record.remove_contact(_demo(20), 0),
            r"^demo: has no annotated contacts"),
    ApiCase("detection-negative-threshold", "contacts",
            lambda i, o: ContactDetectionOptions(rate_threshold=-1.0),
            r"^rate_threshold: expected a positive number"),
    ApiCase("detection-nan-cutoff", "contacts",
            lambda i, o: ContactDetectionOptions(cutoff_hz=NAN),
            r"^cutoff_hz: expected a positive number"),
    ApiCase("detection-unknown-option", "contacts",
            lambda i, o: record.detect_contacts(_demo(wrench=True),
                                                  treshold=1.0),
            r"^unknown detection option 'treshold'"),
    ApiCase("detection-cutoff-above-nyquist", "contacts",
            lambda i, o: record.detect_contacts(_demo(wrench=True),
                                                  cutoff_hz=600.0),
            r"^cutoff_hz: 600 Hz must be below the Nyquist frequency"),
    ApiCase("detection-without-signals", "contacts",
            lambda i, o: record.detect_contacts(_demo()),
            r"^demo: has neither a wrench nor joint torques"),
    # damping profiles
    ApiCase("profile-non-monotone", "profile",
            _h_factory(lambda x: abs(2 * x - 1)),
            r"^h: must be monotonically increasing"),
    ApiCase("profile-h1-not-1", "profile", _h_factory(lambda x: 0.5 * x),
            r"^h: must satisfy h\(1\) = 1"),
    ApiCase("profile-out-of-range", "profile", _h_factory(lambda x: 2 * x),
            r"^h: values must lie within \[0, 1\]"),
    ApiCase("profile-nan", "profile",
            _h_factory(lambda x: NAN if x < 0.5 else 1.0),
            r"^h: must be finite on \[0, 1\]"),
    ApiCase("profile-not-callable", "profile", _h_factory(0.5),
            r"^h: must be callable"),
    ApiCase("profile-domain", "profile",
            lambda i, o: damping.PROFILES["h5"].h(1.5),
            r"^x: must lie in \[0, 1\]"),
    ApiCase("profile-unknown-name-in-params", "profile",
            _params(profile="h9"), r"^profile: unknown name 'h9'"),
    ApiCase("profile-name-instead-of-object", "profile",
            _closed_loop(profile="h5"), r"^profile: must be a ForceProfile"),
    ApiCase("damping-assumption-1", "profile",
            lambda i, o: damping.damping_coefficient(
                1.0, 0.1, 0.0, -0.1, -0.5, damping.PROFILES["h5"]),
            r"^xi_dot1: damping can only slow the mass down"),
    ApiCase("damping-zero-mass", "profile",
            lambda i, o: damping.damping_coefficient(
                0.0, 0.1, 0.0, -0.5, -0.1, damping.PROFILES["h5"]),
            r"^eta: the mass must be positive"),
    # thresholds
    ApiCase("v-ths-zero", "thresholds", _closed_loop(v_ths=0.0),
            r"^v_ths: the touch-down speed must be negative"),
    ApiCase("v-ths-positive-params", "thresholds", _params(v_ths=0.002),
            r"^v_ths: must be a negative speed"),
    ApiCase("p-ths-zero", "thresholds", _closed_loop(p_ths=0.0),
            r"^p_ths: the activation distance must be positive"),
    ApiCase("p-ths-negative-params", "thresholds", _params(p_ths=-0.1),
            r"^p_ths: must be finite and > 0"),
    ApiCase("p-ths-nan", "thresholds", _closed_loop(p_ths=NAN),
            r"^p_ths: must be finite"),
    ApiCase("eps-zero", "thresholds", _closed_loop(eps=0.0),
            r"^eps: the safeguard distance must satisfy 0 < eps < p_ths"),
    ApiCase("eps-negative-params", "thresholds", _params(eps=-1e-4),
            r"^eps: must be finite and > 0"),
    ApiCase("eps-above-p-ths-params", "thresholds",
            _params(p_ths=0.1, eps=0.2),
            r"^eps: the safeguard distance must be below p_ths"),
    ApiCase("v-ths-nan-params", "thresholds", _params(v_ths=NAN),
            r"^v_ths: must be a negative speed"),
    ApiCase("zeta-nan", "thresholds", _closed_loop(zeta=NAN),
            r"^zeta: must be finite"),
    ApiCase("d-max-zero-params", "thresholds", _params(d_max=0.0),
            r"^d_max: must be finite and > 0"),
    ApiCase("method-unknown-params", "thresholds", _params(method="magic"),
            r"^method: must be one of"),
    ApiCase("hold-reaction-not-bool-params", "thresholds",
            _params(hold_reaction="yes"), r"^hold_reaction: must be True"),
    ApiCase("decoupling-without-reaction-params", "thresholds",
            _params(hold_reaction=False),
            r"^hold_reaction: normal decoupling with the constrained"),
    ApiCase("controller-bad-params", "thresholds",
            lambda i, o: ImpactAwareComplianceController(
                _plant(), ImpactAwareParams(p_ths=-0.1)),
            r"^p_ths: must be finite and > 0"),
    ApiCase("controller-context-params-other-method", "thresholds",
            lambda i, o: _set_params(ImpactAwareParams(method="constant")),
            r"^method: 'constant' differs from this controller's"),
    ApiCase("controller-context-params-two-surfaces", "thresholds",
            lambda i, o: _set_params(ImpactAwareParams(
                surfaces=(teach.table_surface(), teach.table_surface()))),
            r"^surfaces: this controller was built for 1 surface"),
    # surfaces
    ApiCase("plane-zero-normal", "surface",
            lambda i, o: teach.Hyperplane((0, 0, 0), (0, 0, 0)),
            r"^normal: must be non-zero"),
    ApiCase("plane-non-unit-normal", "surface",
            lambda i, o: teach.Hyperplane((0, 0, 2), (0, 0, 0)),
            r"^normal: must be unit length, got \|n\| = 2"),
    ApiCase("plane-nan-normal", "surface",
            lambda i, o: teach.Hyperplane((0, NAN, 1), (0, 0, 0)),
            r"^normal: must be finite"),
    ApiCase("plane-two-numbers", "surface",
            lambda i, o: teach.Hyperplane((0, 1), (0, 0, 0)),
            r"^normal: expected 3 numbers"),
    ApiCase("plane-nan-point", "surface",
            lambda i, o: teach.Hyperplane((0, 0, 1), (0, 0, NAN)),
            r"^point: must be finite"),
    ApiCase("pipe-zero-radius", "surface",
            lambda i, o: teach.tangent_plane_above_cylinder((0.5, 0, 0.2),
                                                            0.0),
            r"^radius: must be a positive length"),
    ApiCase("pipe-radius-not-a-number", "surface",
            lambda i, o: teach.tangent_plane_above_cylinder((0.5, 0, 0.2),
                                                            "5 cm"),
            r"^radius: must be a positive length"),
    ApiCase("pipe-zero-up", "surface",
            lambda i, o: teach.tangent_plane_above_cylinder(
                (0.5, 0, 0.2), 0.05, up=(0, 0, 0)),
            r"^up: must be a non-zero 3-vector"),
    ApiCase("params-surface-not-a-surface", "surface",
            _params(surfaces=("plane",)), r"^surfaces: each must be"),
    # TOPP limits and solve
    ApiCase("limits-negative-velocity", "topp",
            lambda i, o: TOPPLimits(velocity=_set(np.ones(7), 2, -1.0)),
            r"^velocity: limits must be finite and > 0 rad/s"),
    ApiCase("limits-zero-velocity", "topp",
            lambda i, o: TOPPLimits(velocity=np.zeros(7)),
            r"^velocity: limits must be finite and > 0 rad/s"),
    ApiCase("limits-six-velocities", "topp",
            lambda i, o: TOPPLimits(velocity=np.ones(6)),
            r"^velocity: expected shape \(7,\)"),
    ApiCase("limits-nan-torque", "topp",
            lambda i, o: TOPPLimits(torque=_set(np.ones(7), 0, NAN)),
            r"^torque: limits must be finite and > 0 N·m"),
    ApiCase("limits-negative-contact-speed", "topp",
            lambda i, o: TOPPLimits(contact_speed=-0.01),
            r"^contact_speed: must be ≥ 0 m/s"),
    ApiCase("limits-nan-contact-speed", "topp",
            lambda i, o: TOPPLimits(contact_speed=NAN),
            r"^contact_speed: must be finite"),
    ApiCase("limits-negative-neighbors", "topp",
            lambda i, o: TOPPLimits(contact_neighbors=-1),
            r"^contact_neighbors: must be an integer ≥ 0"),
    ApiCase("limits-infinite-end-speed", "topp",
            lambda i, o: TOPPLimits(sd_end=INF), r"^sd_end: must be finite"),
    ApiCase("limits-infinite-velocity", "topp",
            lambda i, o: TOPPLimits(velocity=np.full(7, INF)),
            r"^velocity: limits must be finite and > 0 rad/s"),
    ApiCase("limits-negative-acceleration", "topp",
            lambda i, o: TOPPLimits(acceleration=-np.ones(7)),
            r"^acceleration: limits must be finite and > 0 rad/s²"),
    ApiCase("limits-zero-jerk", "topp",
            lambda i, o: TOPPLimits(jerk=np.zeros(7)),
            r"^jerk: limits must be finite and > 0 rad/s³"),
    ApiCase("limits-six-torque-rates", "topp",
            lambda i, o: TOPPLimits(torque_rate=np.ones(6)),
            r"^torque_rate: expected shape \(7,\) in N·m/s"),
    ApiCase("limits-zero-tcp-speed", "topp",
            lambda i, o: TOPPLimits(tcp_speed=0.0),
            r"^tcp_speed: must be > 0 m/s"),
    ApiCase("limits-position-lower-above-upper", "topp",
            lambda i, o: TOPPLimits(position=np.stack([np.ones(7),
                                                       np.zeros(7)])),
            r"^position: expected \(lower, upper\)"),
    ApiCase("limits-formula-not-a-formula", "topp",
            lambda i, o: TOPPLimits(velocity_formula="fr3"),
            r"^velocity_formula: expected a robot.Fr3VelocityFormula"),
    ApiCase("limits-contact-limit-at-liftoffs", "topp",
            lambda i, o: TOPPLimits(contact_limit_at="liftoffs"),
            r"^contact_limit_at: expected one of"),
    ApiCase("limits-unknown-preset", "topp",
            lambda i, o: TOPPLimits.preset("panda"),
            r"^limits: expected a preset in \('paper', 'fr3'\)"),
    ApiCase("limits-preset-unknown-field", "topp",
            lambda i, o: TOPPLimits.preset("fr3", snap=1.0),
            r"^snap: not a field of TOPPLimits"),
    ApiCase("solve-unknown-profile", "topp",
            _solve(profile="smoothest"), r"^profile: expected one of"),
    ApiCase("solve-bang-bang-with-jerk", "topp",
            _solve(profile="bang-bang",
                   limits=lambda: TOPPLimits.preset("fr3")),
            r"^profile: the bang-bang profile's s̈ jumps"),
    ApiCase("solve-smooth-time-objective", "topp",
            _solve(objective="time"), r"^objective: the smooth profile"),
    ApiCase("solve-zero-scp-tolerance", "topp",
            _solve(scp_tolerance=0.0), r"^scp_tolerance: must be > 0"),
    ApiCase("solve-zero-iterations", "topp",
            _solve(max_iterations=0),
            r"^max_iterations: must be an integer ≥ 1"),
    ApiCase("solve-path-outside-position-limits", "topp",
            lambda i, o: plan.solve_topp(JointPath.from_knots(
                Q0 + np.linspace(0, 1, 8)[:, None] * np.array(
                    [0, 0, 0, 3.5, 0, 0, 0])),
                limits=TOPPLimits.preset("fr3")),
            r"^position: the path leaves the upper position limit of joint "
            r"4", TOPPError),
    ApiCase("refinement-negative-margin", "topp",
            lambda i, o: plan.Refinement(margin=-0.01),
            r"^margin: must be in \[0, 0.5\)"),
    # the 1 kHz check
    ApiCase("check-limits-not-limits", "check",
            lambda i, o: _check(np.tile(Q0, (5, 1)), limits="fr3"),
            r"^limits: expected a plan.TOPPLimits"),
    ApiCase("check-one-command", "check",
            lambda i, o: _check(Q0[None]), r"^q: expected \(N ≥ 2, 7\)"),
    ApiCase("check-nan-command", "check",
            lambda i, o: _check(_set(np.tile(Q0, (5, 1)), (2, 3), NAN)),
            r"^q: joint positions must be finite"),
    ApiCase("check-zero-period", "check",
            lambda i, o: _check(np.tile(Q0, (5, 1)), period=0.0),
            r"^period: must be a finite time > 0 s"),
    ApiCase("check-contact-bad-kind", "check",
            lambda i, o: _stream_contact(0.1, (0, 0, 1), "slide"),
            r"^contacts: kind must be 'touchdown' or 'liftoff'"),
    ApiCase("check-contact-zero-normal", "check",
            lambda i, o: _stream_contact(0.1, (0, 0, 0)),
            r"^contacts: normal"),
    ApiCase("refinement-zero-tolerance", "topp",
            lambda i, o: plan.Refinement(tolerance=0.0),
            r"^tolerance: must be > 0"),
    ApiCase("solve-unknown-objective", "topp",
            _solve(objective="fastest"), r"^objective: expected one of"),
    ApiCase("solve-two-point-grid", "topp", _solve(grid=2),
            r"^grid: need at least 3 points, got 2"),
    ApiCase("solve-grid-not-increasing", "topp",
            _solve(grid=[0.0, 0.5, 0.4, 1.0]),
            r"^grid: an array grid must be finite, strictly increasing"),
    ApiCase("solve-unknown-solver", "topp", _solve(solver="gurobi"),
            r"^solver: expected one of \('clarabel', 'osqp'\)"),
    ApiCase("solve-plant-not-a-plant", "topp", _solve(plant="fr3"),
            r"^plant: expected a finalized FR3 MultibodyPlant"),
    ApiCase("solve-not-a-path", "topp",
            lambda i, o: plan.solve_topp(np.zeros((10, 7))),
            r"^path: expected a kinteach_drake\.plan\.JointPath"),
    ApiCase("solve-contact-speed-zero", "topp",
            _solve(True, limits=lambda: TOPPLimits(contact_speed=0.0)),
            r"^contact_speed: a limit of 0 at grid index \d+", TOPPError),
    ApiCase("solve-torque-below-gravity", "topp",
            _solve(limits=lambda: TOPPLimits(torque=np.full(7, 0.5))),
            r"^torque: the limit of joint \d \(0\.5 N·m\) is below its "
            r"gravity load .* at grid index \d+", TOPPError),
    ApiCase("solve-start-speed-too-high", "topp",
            _solve(limits=lambda: TOPPLimits(sd_start=1e3)),
            r"^sd_start: ṡ = 1000 1/s at grid index 0 exceeds", TOPPError),
    # path
    ApiCase("knots-three", "path",
            lambda i, o: JointPath.from_knots(np.tile(Q0, (3, 1))),
            r"^q: a cubic path needs at least 4 knots, got 3"),
    ApiCase("knots-zero-length", "path",
            lambda i, o: JointPath.from_knots(np.tile(Q0, (5, 1))),
            r"^q: consecutive knots must differ"),
    ApiCase("knots-nan", "path",
            lambda i, o: JointPath.from_knots(_set(_demo(20).q, (4, 1), NAN)),
            r"^q: knots must be finite"),
    ApiCase("knots-contact-non-unit-normal", "path",
            lambda i, o: JointPath.from_knots(_demo(20).q, contacts=[PathContact(
                index=5, s=0.0, kind="touchdown", normal=(0, 0, 2))]),
            r"^contacts: normal: must be unit length"),
    ApiCase("extract-stationary-recording", "path",
            lambda i, o: extract_path(Demonstration.from_arrays(
                np.arange(200) * 1e-3, np.tile(Q0, (200, 1)))),
            r"^demo: the joint-space path is only 0 rad long"),
    ApiCase("extract-three-points", "path",
            lambda i, o: extract_path(_demo(), n_points=3),
            r"^n_points: expected an integer ≥ 4, got 3"),
    ApiCase("extract-cutoff-above-nyquist", "path",
            lambda i, o: extract_path(_demo(), filter_cutoff_hz=900.0),
            r"^filter_cutoff_hz: expected a cutoff in \(0, 500\) Hz"),
    # trajectory
    ApiCase("traj-csv-missing-column", "trajectory",
            _load_traj(_traj_text(TRAJ_HEADER[:-1])),
            r"traj\.csv: missing column 'ddq7'"),
    ApiCase("traj-csv-non-monotonic-t", "trajectory",
            _load_traj(_traj_text(times=(0.0, 0.001, 0.001, 0.003))),
            r"traj\.csv: line 4, column 't': time 0\.001 does not increase"),
    ApiCase("traj-csv-non-numeric", "trajectory",
            _load_traj(_traj_text().replace("0.001,", "x,", 1)),
            r"traj\.csv: line 3, column 't': expected a finite number, got "
            r"'x'"),
    ApiCase("traj-csv-empty", "trajectory", _load_traj(""),
            r"traj\.csv: empty file"),
    ApiCase("traj-csv-one-sample", "trajectory",
            _load_traj(_traj_text(times=(0.0,))),
            r"traj\.csv: need at least 2 samples, got 1"),
    ApiCase("traj-csv-missing-file", "trajectory",
            lambda i, o: plan.load_trajectory_csv(i / "none.csv"),
            r"none\.csv: no such file"),
    ApiCase("time-negative-b", "trajectory",
            lambda i, o: plan.reconstruct_time([0, 0.5, 1], [0, -1, 0]),
            r"^b: ṡ² must be ≥ 0, got -1 at index 1"),
    ApiCase("time-stopped-interval", "trajectory",
            lambda i, o: plan.reconstruct_time([0, 0.5, 1], [0, 0, 1]),
            r"^b: ṡ = 0 at both ends of interval 0"),
    ApiCase("resample-zero-rate", "trajectory",
            lambda i, o: plan.resample(
                _path(), plan.solve_topp(_path(), refinement=None),
                rate_hz=0.0),
            r"^rate_hz: must be a finite rate > 0 Hz"),
    ApiCase("traj-save-missing-folder", "trajectory",
            lambda i, o: plan.Trajectory(
                t=np.arange(3.0), q=np.zeros((3, 7)), dq=np.zeros((3, 7)),
                ddq=np.zeros((3, 7))).save_csv(o / "missing" / "traj.csv"),
            r"folder .*missing does not exist"),
    # output folders
    ApiCase("out-under-a-file", "output",
            lambda i, o: fileio.ensure_output_dir(_a_file(i) / "run"),
            r"^out: cannot create folder .*a-file\.txt/run \(Not a "
            r"directory\)"),
    ApiCase("out-is-a-file", "output",
            lambda i, o: fileio.ensure_output_dir(_a_file(i)),
            r"^out: .*a-file\.txt exists and is not a folder"),
    ApiCase("out-in-proc", "output",
            lambda i, o: fileio.ensure_output_dir("/proc/kinteach-bad-input",
                                                  argument="out_dir"),
            r"^out_dir: cannot create folder /proc/kinteach-bad-input"),
    # operator
    ApiCase("phase-unknown-kind", "operator",
            lambda i, o: teach.Phase("jump"), r"^kind: must be one of"),
    ApiCase("phase-approach-without-target", "operator",
            lambda i, o: teach.Phase("approach"),
            r"^to: a approach phase needs a target"),
    ApiCase("phase-target-two-numbers", "operator",
            lambda i, o: teach.Phase("wipe", to=(0.5, 0.1)),
            r"^to: expected 3 finite numbers"),
    ApiCase("phase-target-not-numbers", "operator",
            lambda i, o: teach.Phase("wipe", to=("x", "y", "z")),
            r"^to: expected 3 finite numbers"),
    ApiCase("phase-negative-force", "operator",
            lambda i, o: teach.Phase("press", force=-5.0),
            r"^force: must be ≥ 0 N"),
    ApiCase("phase-zero-height", "operator",
            lambda i, o: teach.Phase("lift", height=0.0),
            r"^height: must be > 0"),
    ApiCase("phase-nan-speed", "operator",
            lambda i, o: teach.Phase("return", speed=NAN),
            r"^speed: must be > 0"),
    ApiCase("phase-speed-not-a-number", "operator",
            lambda i, o: teach.Phase("return", speed="fast"),
            r"^speed: must be > 0, got 'fast'"),
    ApiCase("participant-zero-stiffness", "operator",
            lambda i, o: teach.Participant(stiffness=0.0),
            r"^stiffness: must be > 0"),
    ApiCase("participant-negative-delay", "operator",
            lambda i, o: teach.Participant(reaction_delay=-0.1),
            r"^reaction_delay: must be a finite value ≥ 0"),
    ApiCase("participant-nan-tremor", "operator",
            lambda i, o: teach.Participant(tremor=NAN),
            r"^tremor: must be a finite value ≥ 0"),
    ApiCase("study-zero-participants", "operator",
            lambda i, o: teach.study_participants(0),
            r"^n: must be a positive number of participants"),
    ApiCase("operator-empty-script", "operator", _operator(script=[]),
            r"^script: must be a non-empty list of Phase"),
    ApiCase("operator-script-of-dicts", "operator",
            _operator(script=[{"kind": "press"}]),
            r"^script: must be a non-empty list of Phase"),
    ApiCase("operator-not-a-participant", "operator",
            _operator(participant={"stiffness": 400.0}),
            r"^participant: must be a Participant"),
    ApiCase("operator-non-unit-normal", "operator",
            _operator(normal=(0, 0, 2)), r"^normal: must be unit length"),
    ApiCase("operator-nan-normal", "operator",
            _operator(normal=(NAN, 0, 0)),
            r"^normal: must be finite"),
    ApiCase("operator-start-two-numbers", "operator",
            _operator(start=(0.5, 0.0)), r"^start: expected 3 finite numbers"),
    ApiCase("operator-zero-cycles", "operator", _operator(cycles=0),
            r"^cycles: must be a positive integer"),
    ApiCase("operator-nan-threshold", "operator",
            _operator(contact_threshold=NAN),
            r"^contact_threshold: must be > 0"),
    # surfaces read from the scene
    ApiCase("scene-surface-unknown-model", "scene",
            lambda i, o: teach.MakeTeachingDiagram(
                params=ImpactAwareParams(
                    surfaces=(teach.SceneSurface("pip"),)),
                environment="pipe"),
            r"^surfaces: SceneSurface\('pip'\) matches no model instance of "
            r"the plant; its model instances are \[.*'pipe'"),
    ApiCase("scene-surface-mesh", "scene",
            lambda i, o: teach.MakeTeachingDiagram(
                params=ImpactAwareParams(
                    surfaces=(teach.SceneSurface("bracket"),)),
                scene=(_mesh_object(i),)),
            r"^surfaces: SceneSurface\('bracket'\): geometry "
            r"'bracket::bracket_0' is a Mesh, which the scene law does not "
            r"support"),
    ApiCase("scene-surface-no-collision-geometry", "scene",
            lambda i, o: teach.MakeTeachingDiagram(
                params=ImpactAwareParams(surfaces=(
                    teach.SceneSurface("WorldModelInstance"),))),
            r"^surfaces: SceneSurface\('WorldModelInstance'\): the model "
            r"instance has no collision geometry"),
    ApiCase("scene-surface-empty-name", "scene",
            lambda i, o: teach.SceneSurface(""),
            r"^model_instance: expected the name of a model instance"),
    ApiCase("scene-surface-negative-tip", "scene",
            lambda i, o: teach.SceneSurface("pipe", tip_radius=-0.01),
            r"^tip_radius: must be a length ≥ 0"),
    ApiCase("scene-surface-evaluated-alone", "scene",
            lambda i, o: teach.SceneSurface("pipe").evaluate(np.zeros(3),
                                                             np.zeros(3)),
            r"^SceneSurface\('pipe'\): its distance comes from SceneGraph"),
    ApiCase("scene-query-unknown-mode", "scene",
            _params(scene_query="magic"), r"^scene_query: must be one of"),
    ApiCase("scene-controller-without-scene-graph", "scene",
            lambda i, o: ImpactAwareComplianceController(
                _plant(), ImpactAwareParams(
                    surfaces=(teach.SceneSurface("pipe"),))),
            r"^scene_graph: SceneSurface\('pipe'.*reads the scene"),
    ApiCase("scene-object-non-unit-axis", "scene",
            lambda i, o: robot.check_scene(robot.SceneObject(
                "plate", ((_box(), _pose()),), axis=(0.0, 0.0, 2.0),
                motion=_motion())),
            r"^scene: 'plate': axis must be a unit 3-vector"),
    ApiCase("scene-object-moving-without-motion", "scene",
            lambda i, o: robot.check_scene(robot.SceneObject(
                "plate", ((_box(), _pose()),), axis=(0.0, 0.0, 1.0))),
            r"^scene: 'plate': a moving object needs motion"),
    ApiCase("scene-object-duplicate-name", "scene",
            lambda i, o: robot.check_scene(
                (robot.sphere_object("ball", (0.5, 0, 0.1), 0.05),) * 2),
            r"^scene: object names must be distinct"),
    ApiCase("scene-object-named-pipe", "scene",
            lambda i, o: teach.MakeTeachingDiagram(
                environment="pipe",
                scene=(robot.sphere_object("pipe", (0.5, 0, 0.1), 0.05),)),
            r"^scene: object names must be distinct, non-empty and not "
            r"'table' or 'pipe'"),
    ApiCase("scene-object-not-a-shape", "scene",
            lambda i, o: robot.check_scene(robot.SceneObject(
                "thing", (("box", _pose()),))),
            r"^scene: 'thing': geometries must be \(Shape, RigidTransform"),
    ApiCase("scene-sphere-zero-radius", "scene",
            lambda i, o: robot.sphere_object("ball", (0.5, 0, 0.1), 0.0),
            r"^radius: must be a length > 0"),
    ApiCase("scene-wedge-opening-along-edge", "scene",
            lambda i, o: robot.wedge_object("v", (0.5, 0, 0.1), (0, 1, 0),
                                            (0, 0.5, 1), 1.0),
            r"^opening: must be perpendicular to edge_axis"),
    ApiCase("scene-wedge-flat", "scene",
            lambda i, o: robot.wedge_object("v", (0.5, 0, 0.1), (0, 1, 0),
                                            (0, 0, 1), 3.5),
            r"^angle: must be in \(0, π\) rad"),
    ApiCase("surface-normals-shape", "scene",
            lambda i, o: record.with_surface_normals((), [0.0, 0.001],
                                                     np.zeros((3, 3))),
            r"^normals: expected one unit 3-vector per sample time"),
    ApiCase("surface-normals-not-teaching", "scene",
            lambda i, o: record.surface_normals_from_teaching("run", None),
            r"^teaching: expected a TeachingDiagram"),
    # experiments (argument checks before any simulation)
    ApiCase("free-motion-negative-v0", "experiment",
            lambda i, o: _experiments().free_motion.run_free_motion(
                o / "fm", v0s=(-0.5,)),
            r"^v0: approach speeds must be > 0 m/s"),
    ApiCase("safety-zero-trials", "experiment",
            lambda i, o: _experiments().safety.run_safety(o / "s", n=0),
            r"^n: must be a positive number of trials"),
    ApiCase("safety-nan-push", "experiment",
            lambda i, o: _experiments().safety.run_safety(o / "s", n=1,
                                                          push_max=NAN),
            r"^push_max: must be ≥ 0 N"),
    ApiCase("comparison-zero-participants", "experiment",
            lambda i, o: _experiments().comparison.run_comparison(
                o / "c", participants=0),
            r"^participants: must be an integer ≥ 1"),
    ApiCase("comparison-unknown-method", "experiment",
            lambda i, o: _experiments().comparison.run_comparison(
                o / "c", methods=("magic",)),
            r"^methods: must be distinct names"),
    ApiCase("safety-resume-without-journal", "experiment",
            lambda i, o: _experiments().safety.run_safety(o / "s", n=1,
                                                          resume=True),
            r"^resume: there is no .*trials\.jsonl to resume"),
    ApiCase("safety-unknown-law", "experiment",
            lambda i, o: _experiments().safety.run_safety(
                o / "s", n=1, laws=("magic",)),
            r"^laws: must be distinct names"),
    ApiCase("free-motion-unknown-executor", "experiment",
            lambda i, o: _experiments().free_motion.run_free_motion(
                o / "fm", executor="spark"),
            r"^executor: must be one of local, dask, got 'spark'"),
    ApiCase("comparison-scheduler-without-dask", "experiment",
            lambda i, o: _experiments().comparison.run_comparison(
                o / "c", scheduler="tcp://127.0.0.1:8786"),
            r"^scheduler: a scheduler address is for the Dask executor"),
    ApiCase("runner-zero-jobs", "experiment",
            lambda i, o: _experiments().runner.Runner("dask", jobs=0),
            r"^jobs: must be a positive integer, got 0"),
    ApiCase("runner-scheduler-without-port", "experiment",
            lambda i, o: _experiments().runner.Runner(
                "dask", scheduler="tcp://127.0.0.1"),
            r"^scheduler: expected a Dask scheduler address tcp://HOST:PORT"),
    ApiCase("runner-duplicate-keys", "experiment",
            lambda i, o: _experiments().runner.Runner().run(
                [_experiments().runner.Task("a", print)] * 2),
            r"^tasks: keys must be unique"),
    ApiCase("sweep-unknown-axis", "experiment",
            lambda i, o: _experiments().sweep.check_grid({"speed": [1.0]}),
            r"^grid: unknown axis 'speed'"),
    ApiCase("sweep-positive-v-ths", "experiment",
            lambda i, o: _experiments().sweep.check_grid({"v_ths": [0.002]}),
            r"^v_ths: each value must be a negative speed"),
    ApiCase("sweep-unknown-profile", "experiment",
            lambda i, o: _experiments().sweep.check_grid({"profile": ["h9"]}),
            r"^profile: each value must be a profile name"),
    ApiCase("sweep-empty-axis", "experiment",
            lambda i, o: _experiments().sweep.check_grid({"p_ths": []}),
            r"^p_ths: give at least one value"),
    ApiCase("sweep-repeated-values", "experiment",
            lambda i, o: _experiments().sweep.check_grid(
                {"p_ths": [0.1, 0.1]}),
            r"^p_ths: values must be distinct"),
    ApiCase("sweep-additions-not-bool", "experiment",
            lambda i, o: _experiments().sweep.check_grid(
                {"additions": ["yes"]}),
            r"^additions: each value must be true or false"),
    ApiCase("sweep-grid-file-not-json", "experiment",
            lambda i, o: _experiments().sweep.load_grid(
                _write(i / "grid.json", "{profile: h5}")),
            r"grid\.json: not JSON"),
    ApiCase("sweep-grid-file-a-list", "experiment",
            lambda i, o: _experiments().sweep.load_grid(
                _write(i / "grid.json", "[0.1, 0.2]")),
            r"grid\.json: the grid must be a JSON object"),
    ApiCase("damping-law-negative-speeds", "experiment",
            lambda i, o: _experiments().damping_law.DampingLawParameters(
                approach_speeds=(-1.0,)),
            r"^approach_speeds: must be a sequence of positive speeds"),
    ApiCase("wiping-two-points", "experiment",
            lambda i, o: _experiments().wiping.run_wiping(
                o / "w", setup=_experiments().wiping.WipingSetup(n_points=2),
                progress=lambda message: None),
            r"^n_points: expected an integer ≥ 4, got 2"),
    ApiCase("surfaces-negative-v0", "experiment",
            lambda i, o: _experiments().surfaces.run_surfaces(
                o / "s", v0s=(-0.5,)),
            r"^v0: approach speeds must be in \(0, 1\.5\] m/s"),
    ApiCase("surfaces-unknown-case-recipe", "experiment",
            lambda i, o: _experiments().surfaces.rebuild(("cube_case", ())),
            r"^recipe: unknown case factory 'cube_case'"),
    ApiCase("wiping-infinite-contact-speed", "experiment",
            lambda i, o: _experiments().wiping.run_wiping(
                o / "w", setup=_experiments().wiping.WipingSetup(
                    contact_speed=INF), progress=lambda message: None),
            r"^contact_speed: must be finite"),
]


def _bag(**kwargs):
    """A case: a 1 s, 100 Hz bag written by rosbags (write_bag keywords),
    read with ``read`` keywords."""
    read = kwargs.pop("read", {})

    def call(inputs, out):
        from ros_bags import write_bag

        t = np.arange(kwargs.pop("n", 100)) * 0.01
        q = np.tile(Q0, (t.size, 1))
        path = write_bag(inputs / "bag", t, q, **kwargs)
        return load_demonstration(path, **read)
    return call


BAG_CASES = [
    ApiCase("bag-missing-joint-topic", "bag",
            _bag(topics={"joint_states": "/joint_states_other"}),
            r"^joint_states_topic: bag has no topic /franka_robot_state_"
            r"broadcaster/measured_joint_states"),
    ApiCase("bag-named-topic-missing", "bag",
            _bag(read={"wrench_topic": "/ft_sensor"}),
            r"^wrench_topic: bag has no topic /ft_sensor; its topics are"),
    ApiCase("bag-wrong-message-type", "bag",
            _bag(wrench=np.zeros((100, 6)),
                 wrench_type="sensor_msgs/msg/JointState"),
            r"^wrench_topic: topic /franka_robot_state_broadcaster/external_"
            r"wrench_in_base_frame of bag is a sensor_msgs/msg/JointState, "
            r"expected a geometry_msgs/msg/WrenchStamped"),
    ApiCase("bag-unmatched-joint-names", "bag",
            _bag(names=[f"joint_{j}" for j in range(1, 8)]),
            r"^joint_states_topic: the joint names of topic .* do not name "
            r"joints 1, 2, 3, 4, 5, 6, 7 of the arm"),
    ApiCase("bag-empty", "bag", _bag(n=0),
            r"^joint_states_topic: topic /franka_robot_state_broadcaster/"
            r"measured_joint_states of bag has no messages"),
    ApiCase("bag-three-messages", "bag", _bag(n=3),
            r"^bag \(/franka_robot_state_broadcaster/measured_joint_states"
            r"\): t: a demonstration needs at least 4 samples, got 3"),
    ApiCase("bag-time-unit-ns", "bag", _bag(read={"time_unit": "ns"}),
            r"^time_unit: bag is a ROS 2 bag"),
    ApiCase("bag-folder-without-metadata", "bag",
            lambda i, o: load_demonstration(i),
            r"a folder without metadata\.yaml is not a ROS 2 bag"),
    ApiCase("bag-broken-metadata", "bag",
            lambda i, o: ((i / "b").mkdir(), (i / "b" / "metadata.yaml")
                          .write_text("rosbag2_bagfile_information: 3\n"),
                          load_demonstration(i / "b")),
            r"b: cannot read it as a ROS 2 bag"),
    ApiCase("csv-topic-given", "bag",
            lambda i, o: load_demonstration(
                _demo(20).save(i / "rec.csv"), wrench_topic="/w"),
            r"^wrench_topic: rec\.csv is not a ROS 2 bag folder"),
    ApiCase("csv-libfranka-six-external-torques", "recording file",
            _load(_csv_text(HEADER + [f"tau_ext_hat_filtered_{j}"
                                      for j in range(6)],
                            [r + ["0.0"] * 6 for r in _rows()])),
            r"^rec\.csv, line 1: wrong number of external joint torque "
            r"columns"),
    ApiCase("detection-no-tau-ext", "contacts",
            lambda i, o: record.detect_contacts(_demo(wrench=True),
                                                source="external"),
            r"^demo: has no external joint torques"),
    ApiCase("detection-unknown-source", "contacts",
            lambda i, o: ContactDetectionOptions(source="force"),
            r"^source: must be one of 'auto', 'wrench', 'external', "
            r"'torque'"),
    ApiCase("dwell-zero-duration", "dwell",
            lambda i, o: plan.find_dwells(_demo(20), 0.0),
            r"^min_duration: must be a finite number > 0"),
    # robot.inverse_dynamics
    ApiCase("inverse-dynamics-six-joints", "model",
            lambda i, o: robot.inverse_dynamics(
                np.zeros((3, 6)), np.zeros((3, 6)), np.zeros((3, 6))),
            r"^q: expected an N × 7 array, got shape \(3, 6\)"),
    ApiCase("inverse-dynamics-nan-velocity", "model",
            lambda i, o: robot.inverse_dynamics(
                np.tile(Q0, (2, 1)), np.full((2, 7), NAN), np.zeros((2, 7))),
            r"^v: contains NaN or inf"),
    ApiCase("inverse-dynamics-lengths", "model",
            lambda i, o: robot.inverse_dynamics(
                np.tile(Q0, (3, 1)), np.zeros((2, 7)), np.zeros((3, 7))),
            r"^v, vdot: expected the shape of q \(3, 7\)"),
    ApiCase("joint-damping-not-a-plant", "model",
            lambda i, o: robot.joint_damping("fr3"),
            r"^plant: must be a finalized MultibodyPlant"),
    ApiCase("controller-command-short-state", "thresholds",
            lambda i, o: _calc_command(np.zeros(7)),
            r"^x: expected the state \(q, v\), 14 values, got shape \(7,\)"),
]
API_CASES += BAG_CASES


def _calc_command(x):
    controller = ImpactAwareComplianceController(_plant(),
                                                 ImpactAwareParams())
    return controller.CalcCommand(controller.CreateDefaultContext(), x)


@functools.lru_cache(maxsize=None)
def _experiments():
    import types

    from kinteach_drake.experiments import (comparison, damping_law,
                                            free_motion, runner, safety,
                                            surfaces, sweep, wiping)
    return types.SimpleNamespace(
        comparison=comparison, damping_law=damping_law,
        free_motion=free_motion, runner=runner, safety=safety,
        surfaces=surfaces, sweep=sweep, wiping=wiping)


def _write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text)
    return path


def _set_params(params):
    """SetParams of a controller built for one table surface."""
    controller = ImpactAwareComplianceController(
        _plant(), ImpactAwareParams(surfaces=(teach.table_surface(),)))
    controller.SetParams(controller.CreateDefaultContext(), params)


def _mesh_object(folder):
    """A scene object whose one geometry is a mesh (a tetrahedron OBJ)."""
    from pydrake.geometry import Mesh
    from pydrake.math import RigidTransform
    mesh = folder / "tetra.obj"
    mesh.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\n"
                    "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    return robot.SceneObject("bracket", ((Mesh(str(mesh)), RigidTransform()),),
                             RigidTransform([0.5, 0.0, 0.1]))


def _box():
    from pydrake.geometry import Box
    return Box(0.2, 0.2, 0.02)


def _pose():
    from pydrake.math import RigidTransform
    return RigidTransform()


def _motion():
    from pydrake.trajectories import PiecewisePolynomial
    return PiecewisePolynomial.FirstOrderHold([0.0, 1.0], [[0.0, 0.1]])


# numpy ≥ 2 scalar reprs ("np.float64(0.5)") do not belong in a message.
NUMPY_REPR = re.compile(r"\bnp\.\w+\(")


def _files_under(folder: pathlib.Path) -> list:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if not p.is_dir())


@pytest.mark.parametrize("case", API_CASES, ids=[c.id for c in API_CASES])
def test_api_bad_input(case, tmp_path):
    inputs, out = tmp_path / "in", tmp_path / "out"
    inputs.mkdir()
    out.mkdir()
    with warnings.catch_warnings():
        # A RuntimeWarning (0/0, NaN compare) on the way means the input got
        # into arithmetic before it was checked.
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(case.error, match=case.match) as raised:
            case.call(inputs, out)
    message = str(raised.value)
    assert "\n" not in message.strip(), message
    assert not NUMPY_REPR.search(message), message
    if case.error is ValueError:  # not a subclass of ours (TOPPError is not)
        assert type(raised.value) is ValueError
    assert _files_under(out) == []


def test_the_inputs_the_cases_spoil_are_valid(tmp_path):
    """Each case differs from a valid input by one thing, so that it fails
    for the reason its ``match`` names."""
    assert _load(_csv_text())(tmp_path, tmp_path).num_samples == 8
    assert _load_traj(_traj_text())(tmp_path, tmp_path).t.size == 4
    assert Demonstration.from_arrays(*_arrays()).num_samples == 10
    assert _closed_loop()(tmp_path, tmp_path) > 0.0
    assert _params()(tmp_path, tmp_path).p_ths == 0.15
    assert _operator()(tmp_path, tmp_path).cycles == 1
    assert _solve(True, limits=lambda: TOPPLimits(contact_speed=0.01))(
        tmp_path, tmp_path).status == "optimal"
    assert teach.tangent_plane_above_cylinder((0.5, 0, 0.2), 0.05) \
        .normal.tolist() == [0.0, 0.0, 1.0]


def test_api_table_ids_are_unique():
    ids = [c.id for c in API_CASES] + [c.id for c in CLI_CASES]
    assert len(ids) == len(set(ids))


# -- the command line ---------------------------------------------------------

@pytest.fixture(scope="module")
def cli_files(tmp_path_factory):
    """The input files of the CLI cases."""
    from kinteach_drake.record import add_contact

    folder = tmp_path_factory.mktemp("cli-inputs")
    demo = add_contact(_demo(), 1.0, "touchdown", normal=(0, 0, 1))
    files = {
        "recording": demo.save(folder / "rec.npz"),
        "nan_recording": folder / "nan.csv",
        "no_q7": folder / "no_q7.csv",
        "garbage": folder / "garbage.csv",
        "traj_backwards": folder / "traj_backwards.csv",
        "traj_no_ddq7": folder / "traj_no_ddq7.csv",
        "traj": folder / "traj.csv",
        "a_file": folder / "a-file.txt",
        "low_rate": folder / "board20.csv",
        "bag": folder / "bag",
        "bad_summary": folder / "summary-no-times.json",
        "grid_unknown_axis": folder / "grid.json",
        "surfaces": folder / "surfaces.json",
        "surfaces_unknown_kind": folder / "surfaces-torus.json",
        "surfaces_bad_sphere": folder / "surfaces-sphere.json",
    }
    import real_like
    from ros_bags import write_bag

    real_like.write_csv(files["low_rate"], real_like.board_log(0)[0])
    t = np.arange(50) * 0.01
    write_bag(files["bag"], t, np.tile(Q0, (t.size, 1)))
    files["bad_summary"].write_text(
        '{"contacts": [{"kind": "touchdown", "normal": [0, 0, 1]}]}')
    files["nan_recording"].write_text(
        _csv_text(rows=_edit(_rows(), 5, 3, "nan")))
    files["no_q7"].write_text(
        _csv_text(HEADER[:-1], [r[:-1] for r in _rows()]))
    files["garbage"].write_bytes(bytes(range(128, 256)) * 4)
    files["traj_backwards"].write_text(
        _traj_text(times=(0.0, 0.002, 0.001, 0.003)))
    files["traj_no_ddq7"].write_text(_traj_text(TRAJ_HEADER[:-1]))
    files["traj"].write_text(_traj_text())
    files["a_file"].write_text("not a folder\n")
    files["grid_unknown_axis"].write_text('{"speed": [1.0]}\n')
    files["surfaces"].write_text(
        '{"surfaces": [{"kind": "hyperplane", "normal": [0, 0, 1], '
        '"point": [0.5, 0, 0.26]}]}\n')
    files["surfaces_unknown_kind"].write_text(
        '{"surfaces": [{"kind": "torus", "center": [0.5, 0, 0.2]}]}\n')
    files["surfaces_bad_sphere"].write_text(
        '{"surfaces": [{"kind": "sphere", "center": [0.5, 0, 0.2], '
        '"radius": 0}]}\n')
    return files


def _optimize(*extra):
    return lambda f, out: ["optimize", f["recording"], "--out", out / "run",
                           "--points", "60", *extra]


CLI_CASES = [
    # check
    CliCase("cli-check-missing-trajectory", "check",
            lambda f, out: ["check", out.parent / "none.csv"],
            r"none.csv: no such file"),
    CliCase("cli-check-trajectory-no-ddq7", "check",
            lambda f, out: ["check", f["traj_no_ddq7"]],
            r"missing column 'ddq7'"),
    CliCase("cli-check-unknown-limits", "check",
            lambda f, out: ["check", f["traj"], "--limits", "panda"],
            r"^kinteach check: error: argument --limits: invalid choice"),
    CliCase("cli-check-negative-velocity-limit", "check",
            lambda f, out: ["check", f["traj"], "--velocity-limits", "1",
                            "1", "-1", "1", "1", "1", "1"],
            r"--velocity-limits: limits must be finite and > 0 rad/s"),
    CliCase("cli-check-missing-summary", "check",
            lambda f, out: ["check", f["traj"], "--summary",
                            out.parent / "none.json"],
            r"--summary: .*none.json: no such file"),
    CliCase("cli-check-summary-not-json", "check",
            lambda f, out: ["check", f["traj"], "--summary", f["a_file"]],
            r"--summary: .* is not JSON"),
    CliCase("cli-check-summary-without-contact-times", "check",
            lambda f, out: ["check", f["traj"], "--summary",
                            f["bad_summary"]],
            r"--summary: .* is not a summary.json of kinteach optimize"),
    CliCase("cli-check-zero-tcp-speed", "check",
            lambda f, out: ["check", f["traj"], "--tcp-speed", "0"],
            r"--tcp-speed: must be > 0 m/s"),
    # optimize
    CliCase("cli-optimize-unknown-limits", "optimize",
            _optimize("--limits", "panda"),
            r"^kinteach optimize: error: argument --limits: invalid choice"),
    CliCase("cli-optimize-unknown-contact-limit-at", "optimize",
            _optimize("--contact-limit-at", "liftoffs"),
            r"^kinteach optimize: error: argument --contact-limit-at: "
            r"invalid choice"),
    CliCase("cli-optimize-time-with-fr3-limits", "optimize",
            _optimize("--objective", "time"),
            r"--objective: time \(the SOCP\) needs the bang-bang profile"),
    CliCase("cli-optimize-zero-tcp-speed", "optimize",
            _optimize("--tcp-speed", "0"), r"--tcp-speed: must be > 0 m/s"),
    CliCase("cli-optimize-negative-velocity-limit", "optimize",
            _optimize("--velocity-limits", "1", "1", "-1", "1", "1", "1",
                      "1"),
            r"--velocity-limits: limits must be finite and > 0 rad/s"),
    CliCase("cli-optimize-too-few-points", "optimize",
            lambda f, out: ["optimize", f["recording"], "--out", out / "run",
                            "--points", "3"],
            r"--points: need at least 4 knots, got 3"),
    CliCase("cli-optimize-unknown-objective", "optimize",
            _optimize("--objective", "fastest"),
            r"^kinteach optimize: error: argument --objective: invalid "
            r"choice: 'fastest'"),
    CliCase("cli-optimize-time-unit-ms", "optimize",
            _optimize("--time-unit", "ms"),
            r"^kinteach optimize: error: argument --time-unit: invalid "
            r"choice: 'ms'"),
    CliCase("cli-optimize-points-not-a-number", "optimize",
            _optimize("--points", "many"),
            r"argument --points: invalid int value: 'many'"),
    CliCase("cli-optimize-without-out", "optimize",
            lambda f, out: ["optimize", f["recording"]],
            r"the following arguments are required: --out"),
    CliCase("cli-optimize-nan-contact-speed", "optimize",
            _optimize("--contact-speed", "nan"),
            r"--contact-speed: must be finite"),
    CliCase("cli-optimize-contact-speed-zero", "optimize",
            _optimize("--contact-speed", "0"),
            r"contact_speed: a limit of 0 at grid index \d+"),
    CliCase("cli-optimize-torque-below-gravity", "optimize",
            _optimize("--torque-limits", *["1"] * 7),
            r"torque: the limit of joint \d \(1 N·m\) is below its gravity "
            r"load"),
    CliCase("cli-optimize-missing-recording", "optimize",
            lambda f, out: ["optimize", out.parent / "none.npz", "--out",
                            out],
            r"none\.npz: no such file"),
    CliCase("cli-optimize-nan-in-recording", "optimize",
            lambda f, out: ["optimize", f["nan_recording"], "--out", out / "run"],
            r"nan\.csv, line 5, column 'q3': value is nan"),
    CliCase("cli-optimize-out-under-a-file", "optimize",
            lambda f, out: ["optimize", f["recording"], "--out",
                            f["a_file"] / "run"],
            r"--out: cannot create folder .*a-file\.txt/run"),
    CliCase("cli-optimize-out-in-proc", "optimize",
            lambda f, out: ["optimize", f["recording"], "--out",
                            "/proc/kinteach-bad-input/run"],
            r"--out: cannot create folder /proc/kinteach-bad-input/run"),
    # inspect
    CliCase("cli-inspect-missing-column", "inspect",
            lambda f, out: ["inspect", f["no_q7"]],
            r"no_q7\.csv, line 1: wrong number of joint position columns"),
    CliCase("cli-inspect-garbage-file", "inspect",
            lambda f, out: ["inspect", f["garbage"]],
            r"garbage\.csv: not a text \(UTF-8\) CSV file"),
    CliCase("cli-inspect-negative-threshold", "inspect",
            lambda f, out: ["inspect", f["recording"], "--rate-threshold",
                            "-5"],
            r"--rate-threshold: expected a positive number"),
    CliCase("cli-inspect-low-rate-cutoff-above-nyquist", "inspect",
            lambda f, out: ["inspect", f["low_rate"], "--cutoff-hz", "20"],
            r"--cutoff-hz: 20 Hz must be below the Nyquist frequency "
            r"10(\.\d+)? Hz \(half the 20(\.\d+)? Hz sampling rate\); give "
            r"a lower --cutoff-hz, or leave it out"),
    CliCase("cli-optimize-low-rate-path-cutoff", "optimize",
            lambda f, out: ["optimize", f["low_rate"], "--out", out / "run",
                            "--path-cutoff-hz", "15"],
            r"--path-cutoff-hz: expected a cutoff in \(0, 10(\.\d+)?\) Hz"),
    CliCase("cli-optimize-negative-torque-threshold", "optimize",
            _optimize("--torque-threshold", "-1"),
            r"--torque-threshold: expected a positive number"),
    CliCase("cli-optimize-keep-dwell-zero", "optimize",
            _optimize("--keep-dwell", "0"),
            r"--keep-dwell: must be a duration > 0 s"),
    CliCase("cli-optimize-contacts-from-missing", "optimize",
            lambda f, out: ["optimize", f["recording"], "--out", out / "run",
                            "--contacts-from", out.parent / "none.npz"],
            r"--contacts-from: .*none\.npz: no such file"),
    CliCase("cli-inspect-bag-missing-topic", "inspect",
            lambda f, out: ["inspect", f["bag"], "--joint-states-topic",
                            "/joint_states"],
            r"--joint-states-topic: bag has no topic /joint_states"),
    CliCase("cli-inspect-topic-for-csv", "inspect",
            lambda f, out: ["inspect", f["nan_recording"], "--wrench-topic",
                            "/w"],
            r"--wrench-topic: nan\.csv is not a ROS 2 bag folder"),
    CliCase("cli-inspect-plot-in-missing-folder", "inspect",
            lambda f, out: ["inspect", f["recording"], "--plot",
                            out / "missing" / "plot.png"],
            r"--plot: folder .*missing does not exist"),
    # execute
    CliCase("cli-execute-non-monotonic-t", "execute",
            lambda f, out: ["execute", f["traj_backwards"], "--out", out / "run"],
            r"traj_backwards\.csv: line 4, column 't': time 0\.001 does not "
            r"increase"),
    CliCase("cli-execute-missing-column", "execute",
            lambda f, out: ["execute", f["traj_no_ddq7"], "--out", out / "run"],
            r"traj_no_ddq7\.csv: missing column 'ddq7'"),
    CliCase("cli-execute-infinite-settle", "execute",
            lambda f, out: ["execute", f["traj"], "--settle", "inf",
                            "--out", out / "run"],
            r"--settle: must be a finite time ≥ 0 s"),
    CliCase("cli-execute-unknown-environment", "execute",
            lambda f, out: ["execute", f["traj"], "--environment", "moon"],
            r"argument --environment: invalid choice: 'moon'"),
    # teach (checked before Meshcat starts)
    CliCase("cli-teach-unknown-profile", "teach",
            lambda f, out: ["teach", "--out", out / "rec.npz", "--profile",
                            "h9"],
            r"profile: unknown name 'h9'"),
    CliCase("cli-teach-positive-v-ths", "teach",
            lambda f, out: ["teach", "--out", out / "rec.npz", "--v-ths",
                            "0.002"],
            r"v_ths: must be a negative speed"),
    CliCase("cli-teach-recording-suffix", "teach",
            lambda f, out: ["teach", "--out", out / "rec.txt"],
            r"--out: the recording must end in \.npz or \.csv"),
    # experiments
    CliCase("cli-comparison-zero-participants", "experiment",
            lambda f, out: ["experiment", "comparison", "--out", out / "run",
                            "--participants", "0"],
            r"--participants: must be ≥ 1, got 0"),
    CliCase("cli-free-motion-negative-v0", "experiment",
            lambda f, out: ["experiment", "free-motion", "--out", out / "run",
                            "--v0", "-0.5"],
            r"--v0: approach speeds must be > 0 m/s"),
    CliCase("cli-safety-zero-trials", "experiment",
            lambda f, out: ["experiment", "safety", "--out", out / "run",
                            "--n", "0", "--scenes", "0"],
            r"--n: must be a positive number of trials"),
    CliCase("cli-safety-zero-jobs", "experiment",
            lambda f, out: ["experiment", "safety", "--out", out / "run",
                            "--jobs", "0"],
            r"--jobs: must be a positive integer, got 0"),
    CliCase("cli-safety-scheduler-without-dask", "experiment",
            lambda f, out: ["experiment", "safety", "--out", out / "run",
                            "--scheduler", "tcp://127.0.0.1:8786"],
            r"--scheduler: a scheduler address is for the Dask executor; "
            r"add --executor dask"),
    CliCase("cli-sweep-scheduler-not-an-address", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--executor", "dask", "--scheduler", "localhost"],
            r"--scheduler: expected a Dask scheduler address "
            r"tcp://HOST:PORT, got 'localhost'"),
    CliCase("cli-sweep-nothing-listens", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--executor", "dask", "--scheduler",
                            f"tcp://127.0.0.1:{_closed_port()}"],
            r"--scheduler: nothing listens at tcp://127\.0\.0\.1:\d+ "
            r"\(connection refused\)"),
    CliCase("cli-free-motion-unknown-executor", "experiment",
            lambda f, out: ["experiment", "free-motion", "--out", out / "run",
                            "--executor", "spark"],
            r"argument --executor: invalid choice: 'spark'"),
    CliCase("cli-comparison-resume-without-journal", "experiment",
            lambda f, out: ["experiment", "comparison", "--out", out / "run",
                            "--resume"],
            r"--resume: there is no .*run/trials\.jsonl to resume"),
    CliCase("cli-comparison-meshcat-on-dask", "experiment",
            lambda f, out: ["experiment", "comparison", "--out", out / "run",
                            "--meshcat", "--executor", "dask"],
            r"--meshcat: shows the trials in this process"),
    CliCase("cli-sweep-positive-v-ths", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--v-ths", "0.002"],
            r"--v-ths: each value must be a negative speed"),
    CliCase("cli-sweep-zero-p-ths", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--p-ths", "0.1", "0"],
            r"--p-ths: each value must be a distance > 0 m, got 0\.0"),
    CliCase("cli-sweep-grid-unknown-axis", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--grid", f["grid_unknown_axis"]],
            r"grid\.json: unknown axis 'speed'"),
    CliCase("cli-sweep-grid-missing", "experiment",
            lambda f, out: ["experiment", "sweep", "--out", out / "run",
                            "--grid", out / "missing.json"],
            r"missing\.json: cannot read the grid \(No such file"),
    CliCase("cli-robot-teach-no-surfaces-file", "robot",
            lambda f, out: ["robot", "teach", "--robot", "sim", "--surfaces",
                            out / "missing.json", "--out", out / "r.npz"],
            r"--surfaces: .*missing\.json: no such file"),
    CliCase("cli-robot-teach-unknown-surface-kind", "robot",
            lambda f, out: ["robot", "teach", "--robot", "sim", "--surfaces",
                            f["surfaces_unknown_kind"], "--out",
                            out / "r.npz"],
            r"--surfaces: .*surface 1: unknown kind 'torus'"),
    CliCase("cli-robot-teach-zero-radius-sphere", "robot",
            lambda f, out: ["robot", "teach", "--robot", "sim", "--surfaces",
                            f["surfaces_bad_sphere"], "--out",
                            out / "r.npz"],
            r"--surfaces: .*surface 1: .*radius"),
    CliCase("cli-robot-teach-recording-suffix", "robot",
            lambda f, out: ["robot", "teach", "--robot", "sim", "--surfaces",
                            f["surfaces"], "--out", out / "r.txt"],
            r"--out: the recording must end in \.npz or \.csv"),
    CliCase("cli-robot-teach-positive-v-ths", "robot",
            lambda f, out: ["robot", "teach", "--robot", "sim", "--surfaces",
                            f["surfaces"], "--out", out / "r.npz",
                            "--v-ths", "0.01"],
            r"--v-ths"),
    CliCase("cli-robot-execute-missing-plan", "robot",
            lambda f, out: ["robot", "execute", out / "missing.csv",
                            "--robot", "sim"],
            r"missing\.csv"),
    CliCase("cli-robot-execute-backwards-plan", "robot",
            lambda f, out: ["robot", "execute", f["traj_backwards"],
                            "--robot", "sim"],
            r"time"),
    CliCase("cli-robot-bad-address", "robot",
            lambda f, out: ["robot", "execute", f["traj"], "--robot",
                            "not an address"],
            r"--robot"),
    CliCase("cli-safety-negative-scenes", "experiment",
            lambda f, out: ["experiment", "safety", "--out", out / "run",
                            "--scenes", "-3"],
            r"--scenes: must be a number of scene trials ≥ 0, got -3"),
    CliCase("cli-teach-unknown-surface", "teach",
            lambda f, out: ["teach", "--out", out / "rec.npz", "--surface",
                            "mesh"],
            r"argument --surface: invalid choice: 'mesh'"),
    CliCase("cli-surfaces-fast-v0", "experiment",
            lambda f, out: ["experiment", "surfaces", "--out", out / "run",
                            "--v0", "2.5"],
            r"--v0: approach speeds must be in \(0, 1\.5\] m/s"),
    CliCase("cli-wiping-too-few-points", "experiment",
            lambda f, out: ["experiment", "wiping", "--out", out / "run",
                            "--points", "2"],
            r"--points: expected an integer ≥ 4, got 2"),
    CliCase("cli-damping-law-out-in-proc", "experiment",
            lambda f, out: ["experiment", "damping-law", "--out",
                            "/proc/kinteach-bad-input"],
            r"--out: cannot create folder /proc/kinteach-bad-input"),
    CliCase("cli-unknown-experiment", "experiment",
            lambda f, out: ["experiment", "juggling"],
            r"^kinteach experiment: error: argument NAME: invalid choice: "
            r"'juggling'"),
    # the command itself
    CliCase("cli-unknown-command", "command",
            lambda f, out: ["fly"],
            r"^kinteach: error: argument COMMAND: invalid choice: 'fly'"),
    CliCase("cli-demo-zero-replay-fps", "command",
            lambda f, out: ["demo", "--out", out / "run", "--replay-fps", "0"],
            r"--replay-fps: must be > 0"),
]

def _closed_port() -> int:
    """A port of 127.0.0.1 where nothing listens (just released)."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# `kinteach: error: ...` (ours) or `kinteach [COMMAND ...]: error: ...`
# (argparse, one line through cli._OneLineParser).
ERROR_LINE = re.compile(r"^kinteach(?: [\w-]+)*: error: \S")


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.id for c in CLI_CASES])
def test_cli_bad_input(case, cli_files, tmp_path, monkeypatch,
                       run_kinteach_in_process):
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.chdir(tmp_path)  # where a stray relative path would land
    code, stdout, stderr = run_kinteach_in_process(*case.argv(cli_files, out))
    assert "Traceback" not in stderr + stdout, stderr
    assert code == 2, (code, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert ERROR_LINE.match(lines[0]), lines[0]
    assert not NUMPY_REPR.search(lines[0]), lines[0]
    assert re.search(case.match, lines[0]), lines[0]
    assert stdout == ""
    # Nothing at all under --out: not even an empty output folder.
    assert sorted(p.name for p in out.rglob("*")) == []
    assert _files_under(tmp_path) == [], "a file outside --out was written"
