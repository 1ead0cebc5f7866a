"""A recorded teaching run (paper §V-A): the :class:`Demonstration` type, its
file formats and their validation.

A demonstration holds time ``t`` (s), joint positions ``q`` (rad) and,
optionally, joint velocities ``dq`` (rad/s), measured joint torques ``tau``
(N·m), the external wrench on the TCP ``wrench`` (base frame, force first:
[fx fy fz mx my mz] in N and N·m) and the robot's own estimate of the
external joint torques ``tau_ext`` (N·m: libfranka's ``tau_ext_hat_filtered``,
franka_ros2's ``external_joint_torques``), plus the annotated contact
transitions and free-form ``meta``.

Wrench convention: in our simulation ``wrench`` is the contact wrench the
environment exerts on the tool, expressed in the base (world) frame. A real
FR3 log's ``O_F_ext_hat_K`` (libfranka's estimate of the external wrench, base
frame) maps onto it; its sign convention may differ from ours, which does not
matter for contact detection (it uses magnitudes and rates) and only flips
the estimated surface normal, whose sign the TOPP does not use.

Files (chosen by suffix):

``.npz``
    our own format, lossless (arrays as written, contacts, meta as JSON).
``.csv``
    a header row, then one row per sample. Columns ``t, q1..q7`` are
    required; ``dq1..dq7``, ``tau1..tau7``, ``fx, fy, fz, mx, my, mz`` and
    ``tau_ext1..tau_ext7`` are optional. libfranka / franka_ros names are
    accepted too: time ``time`` (or ``%time`` from ``rostopic echo -p``),
    ``q_0..q_6`` / ``q[0]..q[6]`` / ``q0..q6``, ``dq_*``, ``tau_J_*``,
    ``O_F_ext_hat_K_0..5``, ``tau_ext_hat_filtered_0..6`` (a ``field.``
    prefix is ignored; other columns are ignored and listed in
    ``meta["ignored_columns"]``). Separators: comma,
    semicolon or tab. Time is in seconds, or in nanoseconds with
    ``time_unit="ns"`` (``"auto"``, the default, takes nanoseconds when
    the time column holds integers whose median step exceeds 1000, which no
    recording in seconds has) (then re-zeroed at the first sample, the
    original
    first stamp kept in ``meta["time_origin_ns"]``, since float seconds
    cannot hold epoch nanoseconds exactly).

    Contacts and meta travel in comment lines *after* the data, one per
    contact (times in s on the file's time axis)::

        # kinteach contact {"time": 0.5, "kind": "touchdown", "normal": null}
        # kinteach meta {"operator": "A"}

    so that the file stays readable by ``numpy.loadtxt(f, delimiter=",",
    skiprows=1)``, ``numpy.genfromtxt(f, delimiter=",", names=True)`` and
    ``pandas.read_csv(f, comment="#")``. Lines starting with ``#`` are
    skipped anywhere in the file. We write every number with Python's
    shortest round-trip representation, so a CSV round trip is lossless.

Validation errors are ``ValueError`` naming the row (``line L`` of a file,
1-based, the header being line 1; ``sample index k``, 0-based, for arrays) and
the column. Exact duplicate rows of a file (common in real logs) are dropped
with a warning that counts them.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import numbers
import pathlib
import re
import warnings
import zipfile

import numpy as np

from kinteach_drake.robot import NUM_JOINTS, unit_vector

KINDS = ("touchdown", "liftoff")  # of a ContactTransition
MIN_SAMPLES = 4
# Measured or simulated positions may overshoot the model's limits slightly
# (encoder noise, soft joint limits in simulation); beyond this it is a unit
# or column-order error.
JOINT_LIMIT_TOLERANCE = 0.01  # rad
NPZ_FORMAT = "kinteach-demonstration/1"
CSV_TAG = "# kinteach"
# time_unit="auto": integer stamps whose median step exceeds this are ns.
_NS_STEP = 1000.0

_GROUP_SIZES = {"q": NUM_JOINTS, "dq": NUM_JOINTS, "tau": NUM_JOINTS,
                "wrench": 6, "tau_ext": NUM_JOINTS}
_OUR_COLUMNS = {
    "q": [f"q{i + 1}" for i in range(NUM_JOINTS)],
    "dq": [f"dq{i + 1}" for i in range(NUM_JOINTS)],
    "tau": [f"tau{i + 1}" for i in range(NUM_JOINTS)],
    "wrench": ["fx", "fy", "fz", "mx", "my", "mz"],
    "tau_ext": [f"tau_ext{i + 1}" for i in range(NUM_JOINTS)],
}
_OPTIONAL = ("dq", "tau", "wrench", "tau_ext")


def _sample_label(k: int) -> str:
    return f"sample index {k}"


def _default_column(group: str, j: int) -> str:
    return _OUR_COLUMNS[group][j] if group in _OUR_COLUMNS else group


def _as_array(value, name: str, ncols: int | None) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected an array of numbers, got "
            f"{type(value).__name__}") from None
    if ncols is None:
        if array.ndim != 1:
            raise ValueError(
                f"{name}: expected shape (N,), got {array.shape}")
    elif array.ndim != 2 or array.shape[1] != ncols:
        raise ValueError(
            f"{name}: expected shape (N, {ncols}), got {array.shape}")
    return array


def _check_arrays(t, q, dq=None, tau=None, wrench=None, tau_ext=None, *,
                  row=_sample_label, column=_default_column) -> dict:
    """Validated float copies of the arrays (see Demonstration.from_arrays).

    ``row(k)`` names sample k in messages, ``column(group, j)`` names column j
    of a group ("t", "q", "dq", "tau", "wrench").
    """
    arrays = {"t": _as_array(t, "t", None), "q": _as_array(q, "q", NUM_JOINTS)}
    for name, value in (("dq", dq), ("tau", tau), ("wrench", wrench),
                        ("tau_ext", tau_ext)):
        arrays[name] = None if value is None else _as_array(
            value, name, _GROUP_SIZES[name])
    n = arrays["t"].shape[0]
    for name, array in arrays.items():
        if array is not None and array.shape[0] != n:
            raise ValueError(
                f"{name}: has {array.shape[0]} samples but t has {n}; every "
                "array needs one row per time sample")
    # Before the NaN check, which cannot reshape an empty array.
    if n < MIN_SAMPLES:
        raise ValueError(
            f"t: a demonstration needs at least {MIN_SAMPLES} samples, got "
            f"{n}")
    for name, array in arrays.items():
        if array is None:
            continue
        bad = np.argwhere(~np.isfinite(array.reshape(n, -1)))
        if bad.size:
            k, j = bad[0]
            label = column("t", 0) if name == "t" else column(name, j)
            raise ValueError(
                f"{row(k)}, column {label}: value is "
                f"{array.reshape(n, -1)[k, j]} (NaN/inf are not allowed); "
                "remove or repair that sample")
    t = arrays["t"]
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "repeats" if steps[k - 1] == 0.0 else "goes backwards"
        raise ValueError(
            f"{row(k)}, column {column('t', 0)}: time {what} "
            f"({float(t[k])!r} s after {float(t[k - 1])!r} s at "
            f"{row(k - 1)}); time must "
            "increase strictly (drop exact duplicate samples)")
    from kinteach_drake.robot import GetFr3Limits

    limits = GetFr3Limits()
    q = arrays["q"]
    lower = limits.position_lower - JOINT_LIMIT_TOLERANCE
    upper = limits.position_upper + JOINT_LIMIT_TOLERANCE
    bad = np.argwhere((q < lower) | (q > upper))
    if bad.size:
        k, j = bad[0]
        raise ValueError(
            f"{row(k)}, column {column('q', j)}: joint {j + 1} is "
            f"{q[k, j]:.6g} rad, outside the FR3 limits "
            f"[{limits.position_lower[j]:.4f}, {limits.position_upper[j]:.4f}]"
            f" rad (tolerance {JOINT_LIMIT_TOLERANCE} rad); check the units "
            "(rad) and the joint order")
    return arrays


def _check_contacts(contacts, t, q) -> tuple[ContactTransition, ...]:
    if isinstance(contacts, ContactTransition):
        contacts = (contacts,)
    try:
        contacts = tuple(contacts)
    except TypeError:
        raise ValueError(
            "contacts: expected a sequence of ContactTransition, got "
            f"{type(contacts).__name__}") from None
    n = t.shape[0]
    seen = set()
    for c in contacts:
        if not isinstance(c, ContactTransition):
            raise ValueError(
                "contacts: expected ContactTransition items, got "
                f"{type(c).__name__}")
        if not 0 <= c.index < n:
            raise ValueError(
                f"contacts: index {c.index} is outside the {n} samples")
        if abs(c.time - t[c.index]) > 1e-9 * max(1.0, abs(t[c.index])):
            raise ValueError(
                f"contacts: the {c.kind} at index {c.index} has time "
                f"{c.time!r} s but that sample is at {float(t[c.index])!r} s; "
                "use "
                "add_contact, which snaps to a sample")
        if not np.allclose(c.q, q[c.index], rtol=0.0, atol=1e-9):
            raise ValueError(
                f"contacts: the {c.kind} at index {c.index} carries a q that "
                "differs from the recording's q at that sample; use "
                "add_contact, which takes q from the recording")
        if (c.index, c.kind) in seen:
            raise ValueError(
                f"contacts: two {c.kind} transitions at sample index "
                f"{c.index}; remove one")
        seen.add((c.index, c.kind))
    return tuple(sorted(contacts,
                        key=lambda c: (c.index, c.kind == "liftoff")))


def _readonly(array):
    if array is not None:
        array.setflags(write=False)
    return array


@dataclasses.dataclass(frozen=True, eq=False)
class ContactTransition:
    """A touch-down or lift-off at one sample of a demonstration.

    Attributes:
        index: sample index in the demonstration.
        time: sample time, s.
        kind: ``"touchdown"`` or ``"liftoff"``.
        q: joint positions at the sample (7,), rad.
        normal: unit surface normal in the base frame (3,), or None when
            unknown. A non-unit (non-zero) vector is normalised.
    """

    index: int
    time: float
    kind: str
    q: np.ndarray
    normal: np.ndarray | None = None

    def __post_init__(self):
        if isinstance(self.index, bool) or not isinstance(
                self.index, numbers.Integral) or self.index < 0:
            raise ValueError(
                f"index: expected a sample index (int ≥ 0), got "
                f"{self.index!r}")
        object.__setattr__(self, "index", int(self.index))
        try:
            time = float(self.time)
        except (TypeError, ValueError):
            raise ValueError(
                f"time: expected seconds, got {self.time!r}") from None
        if not math.isfinite(time):
            raise ValueError(f"time: must be finite, got {time}")
        object.__setattr__(self, "time", time)
        if self.kind not in KINDS:
            raise ValueError(
                f"kind: must be 'touchdown' or 'liftoff', got {self.kind!r}")
        q = np.array(self.q, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"q: expected 7 finite joint positions (rad), got shape "
                f"{q.shape}")
        q.setflags(write=False)
        object.__setattr__(self, "q", q)
        if self.normal is not None:
            object.__setattr__(self, "normal", _readonly(unit_vector(
                self.normal, "normal", normalize=True)))

    def __eq__(self, other):
        if not isinstance(other, ContactTransition):
            return NotImplemented
        same_normal = (self.normal is None and other.normal is None) or (
            self.normal is not None and other.normal is not None
            and np.array_equal(self.normal, other.normal))
        return (self.index == other.index and self.time == other.time
                and self.kind == other.kind
                and np.array_equal(self.q, other.q) and same_normal)

    __hash__ = None

    def __repr__(self):
        normal = "None" if self.normal is None else \
            "[" + ", ".join(f"{x:.3g}" for x in self.normal) + "]"
        return (f"ContactTransition({self.kind} at t = {self.time:.4f} s, "
                f"index {self.index}, normal {normal})")


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Demonstration:
    """One teaching run (immutable; every instance is validated).

    Attributes:
        t: sample times (N,), s, strictly increasing.
        q: joint positions (N, 7), rad, within the FR3 limits.
        dq: joint velocities (N, 7), rad/s, or None.
        tau: measured joint torques (N, 7), N·m, or None.
        wrench: external wrench on the TCP (N, 6) in the base frame, force
            first [fx fy fz mx my mz], N and N·m, or None.
        contacts: annotated contact transitions, ordered by sample.
        meta: free-form information (JSON-compatible to be saved).
        tau_ext: the robot's estimate of the external joint torques (N, 7),
            N·m (libfranka's tau_ext_hat_filtered), or None.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None = None
    tau: np.ndarray | None = None
    wrench: np.ndarray | None = None
    contacts: tuple[ContactTransition, ...] = ()
    meta: dict = dataclasses.field(default_factory=dict)
    tau_ext: np.ndarray | None = None

    def __post_init__(self):
        self._set_fields(
            _check_arrays(self.t, self.q, self.dq, self.tau, self.wrench,
                          self.tau_ext),
            self.contacts, self.meta)

    @classmethod
    def _from_checked(cls, arrays: dict, *, contacts=(),
                      meta=None) -> "Demonstration":
        """A demonstration from the output of ``_check_arrays`` (which the
        file readers call to name the file's lines in their messages),
        without validating the arrays a second time; contacts and meta are
        validated as usual."""
        demo = cls.__new__(cls)
        demo._set_fields(arrays, contacts, meta)
        return demo

    def _set_fields(self, arrays: dict, contacts, meta):
        for name, array in arrays.items():
            object.__setattr__(self, name, _readonly(array))
        object.__setattr__(self, "contacts",
                           _check_contacts(contacts, self.t, self.q))
        meta = {} if meta is None else meta
        if not isinstance(meta, dict) or not all(
                isinstance(k, str) for k in meta):
            raise ValueError(
                "meta: expected a dict with string keys, got "
                f"{type(meta).__name__}")
        object.__setattr__(self, "meta", dict(meta))

    @classmethod
    def from_arrays(cls, t, q, *, dq=None, tau=None, wrench=None,
                    tau_ext=None, contacts=(), meta=None) -> "Demonstration":
        """A demonstration from arrays (copied), validated: shapes, NaN/inf
        (naming sample and column), time strictly increasing, at least 4
        samples, positions within the FR3 limits (± 0.01 rad)."""
        return cls(t=t, q=q, dq=dq, tau=tau, wrench=wrench, tau_ext=tau_ext,
                   contacts=contacts, meta={} if meta is None else meta)

    @classmethod
    def from_vector_logs(cls, state_log, *, torque_log=None, wrench_log=None,
                         meta=None) -> "Demonstration":
        """A demonstration from Drake ``VectorLog`` objects.

        ``state_log`` holds the FR3 state (14 rows: q then v), ``torque_log``
        the joint torques (7 rows, N·m), ``wrench_log`` the TCP wrench (6
        rows, base frame, force first), all sampled at the same times.
        Samples whose time repeats the previous one (a logger publishing twice
        at one instant) are dropped, keeping the last, with a warning.
        """
        def log_data(log, name, rows):
            try:
                times = np.array(log.sample_times(), dtype=float)
                data = np.array(log.data(), dtype=float)
            except AttributeError:
                raise ValueError(
                    f"{name}: expected a pydrake VectorLog (sample_times(), "
                    f"data()), got {type(log).__name__}") from None
            if data.ndim != 2 or data.shape[0] != rows:
                raise ValueError(
                    f"{name}: expected {rows} rows of data, got shape "
                    f"{data.shape}; log the right output port")
            return times, data.T

        t, state = log_data(state_log, "state_log", 2 * NUM_JOINTS)
        extra = {}
        for name, log, rows in (("torque_log", torque_log, NUM_JOINTS),
                                ("wrench_log", wrench_log, 6)):
            if log is None:
                continue
            times, data = log_data(log, name, rows)
            if times.shape != t.shape or not np.array_equal(times, t):
                raise ValueError(
                    f"{name}: its sample times differ from state_log's; log "
                    "every signal with the same publish period")
            extra[name] = data
        if t.size > 1:
            keep = np.append(np.diff(t) != 0.0, True)
            if not keep.all():
                warnings.warn(
                    f"from_vector_logs: dropped {int(np.sum(~keep))} samples "
                    "whose time repeats the next one (kept the last)",
                    stacklevel=2)
                t, state = t[keep], state[keep]
                extra = {k: v[keep] for k, v in extra.items()}
        return cls.from_arrays(
            t, state[:, :NUM_JOINTS], dq=state[:, NUM_JOINTS:],
            tau=extra.get("torque_log"), wrench=extra.get("wrench_log"),
            meta={"source": "drake VectorLog"} if meta is None else meta)

    # -- derived quantities -------------------------------------------------
    @property
    def num_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """t[-1] − t[0], s."""
        return float(self.t[-1] - self.t[0])

    @property
    def rate_hz(self) -> float:
        """Sampling rate, Hz (1 / median time step)."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def channels(self) -> tuple[str, ...]:
        """The recorded signals, e.g. ("q", "dq", "wrench")."""
        return ("q",) + tuple(name for name in _OPTIONAL
                              if getattr(self, name) is not None)

    def nearest_index(self, time: float) -> int:
        """Index of the sample nearest to ``time`` (s); ValueError if
        ``time`` is outside the recording by more than one median step."""
        try:
            time = float(time)
        except (TypeError, ValueError):
            raise ValueError(f"time: expected seconds, got {time!r}") from None
        step = float(np.median(np.diff(self.t)))
        if not math.isfinite(time) or time < self.t[0] - step or \
                time > self.t[-1] + step:
            raise ValueError(
                f"time: {time!r} s is outside the recording "
                f"[{self.t[0]:.6g}, {self.t[-1]:.6g}] s")
        k = int(np.searchsorted(self.t, time))
        if k == self.num_samples or (
                k > 0 and time - self.t[k - 1] <= self.t[k] - time):
            k -= 1
        return k

    def with_contacts(self, contacts) -> "Demonstration":
        """The same recording with ``contacts`` (replacing the annotated
        ones)."""
        return dataclasses.replace(self, contacts=tuple(contacts))

    def __repr__(self):
        return (f"Demonstration({self.num_samples} samples, "
                f"{self.duration:.4g} s at {self.rate_hz:.4g} Hz, channels "
                f"{'+'.join(self.channels)}, {len(self.contacts)} contacts)")

    # -- files ----------------------------------------------------------------
    def save(self, path) -> pathlib.Path:
        """Writes the demonstration to ``path`` (.npz or .csv, by suffix),
        atomically (temporary file + rename)."""
        from kinteach_drake.fileio import atomic_output

        path = pathlib.Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".npz", ".csv"):
            raise ValueError(
                f"path: unknown recording format {path.suffix!r}; use .npz "
                "or .csv")
        meta_json = _meta_to_json(self.meta)
        with atomic_output(path) as tmp:
            if suffix == ".npz":
                self._write_npz(tmp, meta_json)
            else:
                self._write_csv(tmp, meta_json)
        return path

    def _write_npz(self, path, meta_json):
        arrays = {"format": np.array(NPZ_FORMAT), "t": self.t, "q": self.q,
                  "meta_json": np.array(meta_json)}
        for name in _OPTIONAL:
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        arrays["contact_index"] = np.array(
            [c.index for c in self.contacts], dtype=np.int64)
        arrays["contact_time"] = np.array(
            [c.time for c in self.contacts], dtype=float)
        arrays["contact_kind"] = np.array(
            [c.kind for c in self.contacts], dtype="<U9")
        arrays["contact_normal"] = np.array(
            [np.full(3, np.nan) if c.normal is None else c.normal
             for c in self.contacts], dtype=float).reshape(-1, 3)
        with open(path, "wb") as handle:
            np.savez_compressed(handle, **arrays)

    def _write_csv(self, path, meta_json):
        columns = ["t"] + _OUR_COLUMNS["q"]
        blocks = [self.t[:, None], self.q]
        for name in _OPTIONAL:
            if getattr(self, name) is not None:
                columns += _OUR_COLUMNS[name]
                blocks.append(getattr(self, name))
        data = np.hstack(blocks).tolist()
        with open(path, "w", newline="") as handle:
            handle.write(",".join(columns) + "\n")
            # repr(float) is the shortest string that reads back exactly.
            handle.writelines(",".join(map(repr, row)) + "\n" for row in data)
            for c in self.contacts:
                record = {"time": float(c.time), "kind": c.kind,
                          "normal": None if c.normal is None
                          else c.normal.tolist()}
                handle.write(f"{CSV_TAG} contact {json.dumps(record)}\n")
            handle.write(f"{CSV_TAG} meta {meta_json}\n")


def _meta_to_json(meta: dict) -> str:
    from kinteach_drake.fileio import json_default

    try:
        return json.dumps(meta, default=json_default, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"meta: cannot be saved as JSON ({error}); keep meta to numbers, "
            "strings, lists and dicts") from None


# -- loading --------------------------------------------------------------


def demonstration_from_teaching(teaching, root_context, meta=None
                                ) -> Demonstration:
    """The logged run of a teaching diagram (a ``teach.TeachingDiagram``,
    after simulating it in ``root_context``) as a Demonstration: the FR3
    state, the commanded joint torques and the tool's contact wrench, with
    ``meta``."""
    loggers = getattr(teaching, "loggers", None)
    if not isinstance(loggers, dict) or not {"state", "torque",
                                             "wrench"} <= set(loggers):
        raise ValueError(
            "teaching: expected a TeachingDiagram (with loggers 'state', "
            f"'torque' and 'wrench'), got {type(teaching).__name__}")
    return Demonstration.from_vector_logs(
        loggers["state"].FindLog(root_context),
        torque_log=loggers["torque"].FindLog(root_context),
        wrench_log=loggers["wrench"].FindLog(root_context), meta=meta)


def load_demonstration(path, *, time_unit: str = "auto", **topics
                       ) -> Demonstration:
    """Reads a recording: .npz or .csv (by suffix), or a ROS 2 bag folder
    (``record.bag.read_bag``; ``topics``: its ``joint_states_topic``,
    ``wrench_topic``, ``external_torque_topic``).

    ``time_unit`` ("s", "ns", or "auto": ns for integer stamps with a
    median step above 1000) is the unit of a CSV's time column. Raises
    ValueError, naming the line (1-based, header = line 1) and column, for
    any problem with the file (see the module docstring); warns about exact
    duplicate rows, which it drops.
    """
    from kinteach_drake.record.bag import BAG_TOPICS, is_bag, read_bag

    if time_unit not in ("auto", "s", "ns"):
        raise ValueError(
            f"time_unit: expected 'auto', 's' or 'ns', got {time_unit!r}")
    unknown = sorted(set(topics) - set(BAG_TOPICS))
    if unknown:
        raise ValueError(
            f"unknown argument {unknown[0]!r}; the bag topics are "
            f"{', '.join(BAG_TOPICS)}")
    path = pathlib.Path(path)
    if is_bag(path):
        if time_unit not in ("auto", "s"):
            raise ValueError(
                f"time_unit: {path.name} is a ROS 2 bag, whose header "
                "stamps are nanoseconds; time_unit applies to .csv files "
                "only")
        return read_bag(path, **topics)
    given = [name for name, value in topics.items() if value is not None]
    if given:
        raise ValueError(
            f"{given[0]}: {path.name} is not a ROS 2 bag folder (a folder "
            "with metadata.yaml); topics apply to bags only")
    if path.is_dir():
        raise ValueError(
            f"{path}: a folder without metadata.yaml is not a ROS 2 bag; "
            "give a bag folder, or a .npz or .csv recording")
    suffix = path.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise ValueError(
            f"{path}: unknown recording format {path.suffix!r}; use a .npz "
            "or .csv file")
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if suffix == ".npz":
        if time_unit not in ("auto", "s"):
            raise ValueError(
                f"time_unit: {path.name} is a .npz recording, which stores "
                "seconds; time_unit applies to .csv files only")
        return _read_npz(path)
    return _read_csv(path, time_unit)


def _read_npz(path: pathlib.Path) -> Demonstration:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(
            f"{path}: cannot read it as a .npz recording ({error})") from None
    if str(arrays.get("format", "")) != NPZ_FORMAT:
        raise ValueError(
            f"{path}: not a kinteach recording (no format tag "
            f"{NPZ_FORMAT!r}); convert it with Demonstration.from_arrays")
    for key in ("t", "q", "meta_json", "contact_index", "contact_time",
                "contact_kind", "contact_normal"):
        if key not in arrays:
            raise ValueError(f"{path}: the recording lacks the array {key!r}")
    try:
        meta = json.loads(str(arrays["meta_json"]))
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: meta_json is not valid JSON ({error})") \
            from None
    fields = _check_arrays(arrays["t"], arrays["q"], arrays.get("dq"),
                           arrays.get("tau"), arrays.get("wrench"),
                           arrays.get("tau_ext"),
                           row=lambda k: f"{path.name}: sample index {k}")
    contacts = []
    for index, time, kind, normal in zip(
            arrays["contact_index"], arrays["contact_time"],
            arrays["contact_kind"], arrays["contact_normal"]):
        index = int(index)
        if not 0 <= index < fields["t"].shape[0]:
            raise ValueError(
                f"{path}: contact index {index} is outside the "
                f"{fields['t'].shape[0]} samples")
        contacts.append(ContactTransition(
            index=index, time=float(time), kind=str(kind),
            q=fields["q"][index],
            normal=None if np.all(np.isnan(normal)) else normal))
    return Demonstration._from_checked(fields, contacts=contacts, meta=meta)


# Column names: our own (q1..q7, 1-based) and libfranka / franka_ros ones
# (q_0..q_6, q[0]..q[6], rostopic's q0..q6: 0-based).
_TIME_NAMES = ("t", "time")
_GROUP_BASES = {"q": "q", "dq": "dq", "tau": "tau", "tau_j": "tau",
                "o_f_ext_hat_k": "wrench", "tau_ext": "tau_ext",
                "tau_ext_hat_filtered": "tau_ext"}
# always numbered from 0
_LIBFRANKA_BASES = {"tau_j", "o_f_ext_hat_k", "tau_ext_hat_filtered"}
_NAME = re.compile(
    r"^(?P<base>[a-z_]+?)"
    r"(?:_(?P<sep>\d+)|\[(?P<bracket>\d+)\]|(?P<bare>\d+))$")


def _canonical(name: str) -> str:
    name = name.strip().strip('"').strip().lower()
    name = name.lstrip("%")
    if name.startswith("field."):
        name = name[len("field."):]
    return name


def _map_columns(header: list[str]) -> tuple[int, dict, list[str]]:
    """(time column, {group: [column per component]}, ignored names)."""
    time_columns = []
    # group -> component number -> [(column, naming style)]
    found: dict[str, dict[int, list]] = {g: {} for g in _GROUP_SIZES}
    wrench_names = {n: j for j, n in enumerate(_OUR_COLUMNS["wrench"])}
    ignored = []
    for c, raw in enumerate(header):
        name = _canonical(raw)
        if name == "":
            continue
        if name in _TIME_NAMES:
            time_columns.append(c)
            continue
        if name in wrench_names:
            found["wrench"].setdefault(wrench_names[name], []).append(
                (c, "ours"))
            continue
        match = _NAME.match(name)
        group = _GROUP_BASES.get(match["base"]) if match else None
        if group is None:
            ignored.append(raw.strip())
            continue
        style = "bare" if match["bare"] is not None and \
            match["base"] not in _LIBFRANKA_BASES else "zero"
        number = int(match["sep"] or match["bracket"] or match["bare"])
        found[group].setdefault(number, []).append((c, style))

    def names(indices):
        return ", ".join(repr(header[i].strip()) for i in indices)

    if not time_columns:
        raise ValueError(
            "missing time column: expected 't' or 'time' in the header, "
            "separated by commas, semicolons or tabs (found "
            f"{', '.join(repr(h.strip()) for h in header[:12])}"
            f"{', ...' if len(header) > 12 else ''})")
    if len(time_columns) > 1:
        raise ValueError(
            f"ambiguous time columns {names(time_columns)}; keep one")
    groups = {}
    for group, size in _GROUP_SIZES.items():
        entries = found[group]
        if not entries:
            if group == "q":
                raise ValueError(
                    "missing joint position columns: expected q1..q7 (or "
                    "libfranka's q_0..q_6 / q[0]..q[6]) in the header")
            continue
        styles = {s for cols in entries.values() for _, s in cols}
        numbers = set(entries)
        # Bare numbers are ours (1-based) unless a 0 is present (rostopic).
        zero_based = "zero" in styles or 0 in numbers
        expected = set(range(size)) if zero_based else set(range(1, size + 1))
        if group == "wrench" and "ours" in styles:
            expected = set(range(size))
            if len(styles) > 1:
                raise ValueError(
                    "ambiguous wrench columns: both fx..mz and "
                    "O_F_ext_hat_K_* are present; keep one set")
        label = {"q": "joint position", "dq": "joint velocity",
                 "tau": "joint torque", "wrench": "wrench",
                 "tau_ext": "external joint torque"}[group]
        missing = sorted(expected - numbers)
        extra = sorted(numbers - expected)
        if missing or extra:
            have = names(sorted(c for cols in entries.values()
                                for c, _ in cols))
            raise ValueError(
                f"wrong number of {label} columns: found {have}; give all "
                f"{size} ({', '.join(_OUR_COLUMNS[group])})"
                + ("" if group == "q" else " or none"))
        duplicated = [n for n, cols in entries.items() if len(cols) > 1]
        if duplicated:
            raise ValueError(
                f"ambiguous {label} columns "
                f"{names([c for c, _ in entries[duplicated[0]]])}; keep one")
        ordered = sorted(numbers)
        groups[group] = [entries[n][0][0] for n in ordered]
    return time_columns[0], groups, ignored


def _read_csv(path: pathlib.Path, time_unit: str) -> Demonstration:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) CSV file") from None
    data_lines, line_numbers = [], []
    contacts_records, meta = [], None
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            if stripped.startswith(CSV_TAG + " "):
                contacts_records, meta = _read_annotation(
                    path, number, stripped, contacts_records, meta)
            continue
        data_lines.append(line)
        line_numbers.append(number)
    if not data_lines:
        raise ValueError(f"{path}: the file is empty (no header row)")
    has_meta = meta is not None
    meta = meta or {}
    header_line = data_lines[0]
    delimiter = next((d for d in (",", ";", "\t") if d in header_line), ",")
    rows = list(csv.reader(data_lines, delimiter=delimiter))
    header, rows = rows[0], rows[1:]
    header_number, line_numbers = line_numbers[0], line_numbers[1:]
    where = f"{path.name}"
    try:
        time_column, groups, ignored = _map_columns(header)
    except ValueError as error:
        raise ValueError(f"{where}, line {header_number}: {error}") from None
    for row, number in zip(rows, line_numbers):
        if len(row) != len(header):
            raise ValueError(
                f"{where}, line {number}: expected {len(header)} fields (as "
                f"in the header), found {len(row)}")
    used = [time_column]
    offsets = {}
    for group, cols in groups.items():
        offsets[group] = len(used)
        used += cols
    cells = np.array([[row[c] for c in used] for row in rows], dtype=str) \
        if rows else np.empty((0, len(used)), dtype=str)
    try:
        values = cells.astype(float)
    except ValueError:
        values = None
    if values is None:
        for i, row in enumerate(rows):
            for c in used:
                try:
                    float(row[c])
                except ValueError:
                    cell = row[c].strip()
                    raise ValueError(
                        f"{where}, line {line_numbers[i]}, column "
                        f"{header[c].strip()!r}: "
                        + ("empty cell" if not cell else
                           f"{cell[:20]!r} is not a number")) from None
    keys = values.copy()
    time_ns = None
    if time_unit == "auto":
        stamps = values[:, 0]
        time_unit = "ns" if stamps.size > 1 and np.all(
            stamps == np.round(stamps)) and np.median(
            np.abs(np.diff(stamps))) > _NS_STEP else "s"
    if time_unit == "ns" and len(rows):
        try:
            time_ns = cells[:, 0].astype(np.int64)
        except (ValueError, OverflowError):
            time_ns = np.round(values[:, 0]).astype(np.int64)
        keys[:, 0] = 0.0
    # Exact duplicates of the previous row (loggers that publish twice).
    same = np.all(keys[1:] == keys[:-1], axis=1)
    if time_ns is not None:
        same &= time_ns[1:] == time_ns[:-1]
    keep = np.concatenate([[True], ~same])
    if not keep.all():
        warnings.warn(
            f"{where}: dropped {int(np.sum(~keep))} exact duplicate rows",
            stacklevel=2)
        values = values[keep]
        line_numbers = [n for n, k in zip(line_numbers, keep) if k]
        if time_ns is not None:
            time_ns = time_ns[keep]
    meta = dict(meta)
    if not has_meta:  # a foreign log: say where it came from
        meta["source"] = path.name
        if ignored:
            meta["ignored_columns"] = ignored
    t = values[:, 0]
    if time_ns is not None:
        t = (time_ns - time_ns[0]).astype(float) * 1e-9
        meta["time_origin_ns"] = int(time_ns[0])

    def column(group, j):
        c = time_column if group == "t" else groups[group][j]
        return repr(header[c].strip())

    def block(group):
        if group not in groups:
            return None
        start = offsets[group]
        return values[:, start:start + len(groups[group])]

    fields = _check_arrays(
        t, block("q"), block("dq"), block("tau"), block("wrench"),
        block("tau_ext"), row=lambda k: f"{where}, line {line_numbers[k]}",
        column=column)
    step = np.median(np.diff(fields["t"]))
    if time_unit == "s" and step > 1.0:
        raise ValueError(
            f"{where}: the median time step is {step:.4g} s; if the time "
            "column is in nanoseconds, use time_unit='ns' (kinteach: "
            "--time-unit ns)")
    demo = Demonstration._from_checked(fields, meta=meta)
    contacts = []
    for number, record in contacts_records:
        try:
            k = demo.nearest_index(record["time"])
        except ValueError as error:
            raise ValueError(f"{where}, line {number}: contact {error}") \
                from None
        if abs(demo.t[k] - record["time"]) > 0.5 * step:
            raise ValueError(
                f"{where}, line {number}: contact time {record['time']!r} s "
                "is not near any sample")
        try:
            contacts.append(ContactTransition(
                index=k, time=float(demo.t[k]), kind=record["kind"],
                q=demo.q[k], normal=record.get("normal")))
        except ValueError as error:
            raise ValueError(f"{where}, line {number}: {error}") from None
    try:
        return Demonstration._from_checked(fields, contacts=contacts,
                                           meta=demo.meta)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def _read_annotation(path, number, line, contacts, meta):
    rest = line[len(CSV_TAG):].strip()
    kind, _, payload = rest.partition(" ")
    if kind not in ("contact", "meta"):
        return contacts, meta
    try:
        value = json.loads(payload)
    except json.JSONDecodeError as error:
        raise ValueError(
            f"{path.name}, line {number}: cannot read the {kind} annotation "
            f"({error.msg}); expected JSON after '{CSV_TAG} {kind} '") \
            from None
    if kind == "meta":
        if not isinstance(value, dict):
            raise ValueError(
                f"{path.name}, line {number}: the meta annotation must be a "
                "JSON object")
        return contacts, value
    if not isinstance(value, dict) or "time" not in value or \
            "kind" not in value:
        raise ValueError(
            f"{path.name}, line {number}: a contact annotation needs "
            '{"time": seconds, "kind": "touchdown"|"liftoff"}')
    if not isinstance(value["time"], (int, float)) or isinstance(
            value["time"], bool):
        raise ValueError(
            f"{path.name}, line {number}: contact time must be a number of "
            "seconds")
    return contacts + [(number, value)], meta
