"""Demonstration: construction, validation, file formats (paper §V-A).

``BAD_FILES`` (one bad recording per validation rule) is shared with
test_inspect_cli.py, which runs the same files through the CLI."""

import dataclasses
import pathlib
import warnings

import numpy as np
import pytest

from kinteach_drake import robot
from kinteach_drake.record import (ContactTransition, Demonstration,
                                   add_contact, load_demonstration)

N = 50
RATE_HZ = 1000.0


def make_demo(n=N, *, channels=("dq", "tau", "wrench"), seed=0,
              contacts=True):
    rng = np.random.default_rng(seed)
    t = 0.25 + np.arange(n) / RATE_HZ + rng.uniform(0, 1e-5, n)
    q = robot.FR3_READY_Q + rng.uniform(-0.3, 0.3, (n, 7))
    kwargs = {name: rng.normal(0, 3, (n, size)) for name, size in
              (("dq", 7), ("tau", 7), ("wrench", 6)) if name in channels}
    demo = Demonstration.from_arrays(
        t, q, **kwargs, meta={"operator": "A", "trial": 3,
                              "gains": np.array([1.0, 2.0])})
    if contacts:
        demo = add_contact(demo, t[10], "touchdown", normal=[0.1, 0.2, 1.0])
        demo = add_contact(demo, t[30], "liftoff")
    return demo


def assert_same(a: Demonstration, b: Demonstration):
    for name in ("t", "q", "dq", "tau", "wrench"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.contacts == b.contacts


# -- construction and validation through the API ---------------------------


def test_from_arrays_and_derived_quantities():
    demo = make_demo()
    assert demo.num_samples == N
    assert demo.duration == pytest.approx(demo.t[-1] - demo.t[0])
    assert demo.rate_hz == pytest.approx(RATE_HZ, rel=1e-2)
    assert demo.channels == ("q", "dq", "tau", "wrench")
    assert "50 samples" in repr(demo)
    with pytest.raises(dataclasses.FrozenInstanceError):
        demo.t = demo.t
    with pytest.raises(ValueError):
        demo.q[0, 0] = 0.0  # arrays are read-only


def test_from_arrays_copies_its_inputs():
    t = np.arange(5) * 1e-3
    q = np.tile(robot.FR3_READY_Q, (5, 1))
    demo = Demonstration.from_arrays(t, q)
    q[0, 0] = 1.0
    assert demo.q[0, 0] == 0.0


def _arrays(n=10):
    t = np.arange(n) * 1e-3
    return t, np.tile(robot.FR3_READY_Q, (n, 1))


def _with(array, index, value):
    array = np.array(array, dtype=float)
    array[index] = value
    return array


API_ERRORS = [
    ("q shape", lambda t, q: dict(t=t, q=q[:, :6]), r"q: expected shape"),
    ("t shape", lambda t, q: dict(t=t[:, None], q=q), r"t: expected shape"),
    ("lengths", lambda t, q: dict(t=t, q=q, dq=q[:-1]),
     r"dq: has 9 samples but t has 10"),
    ("nan q", lambda t, q: dict(t=t, q=_with(q, (4, 2), np.nan)),
     r"sample index 4, column q3: value is nan"),
    ("inf wrench", lambda t, q: dict(t=t, q=q, wrench=_with(
        np.zeros((10, 6)), (7, 2), np.inf)),
     r"sample index 7, column fz: value is inf"),
    ("nan t", lambda t, q: dict(t=_with(t, 3, np.nan), q=q),
     r"sample index 3, column t"),
    ("backwards", lambda t, q: dict(t=_with(t, 5, 0.0035), q=q),
     r"sample index 5, column t: time goes backwards"),
    ("repeats", lambda t, q: dict(t=_with(t, 5, 0.004), q=q),
     r"sample index 5, column t: time repeats"),
    ("too few", lambda t, q: dict(t=t[:3], q=q[:3]), r"at least 4 samples"),
    ("joint limit", lambda t, q: dict(t=t, q=_with(q, (6, 3), 0.0)),
     r"sample index 6, column q4: joint 4 is 0 rad, outside the FR3 limits"),
    ("not numbers", lambda t, q: dict(t=t, q=[["a"] * 7] * 10),
     r"q: expected an array of numbers"),
]


@pytest.mark.parametrize("case", API_ERRORS, ids=[c[0] for c in API_ERRORS])
def test_from_arrays_validation(case):
    _, build, pattern = case
    with pytest.raises(ValueError, match=pattern):
        Demonstration.from_arrays(**build(*_arrays()))


def test_joint_limit_tolerance():
    limits = robot.GetFr3Limits()
    t, q = _arrays()
    q[:, 3] = limits.position_upper[3] + 0.005  # within 0.01 rad
    Demonstration.from_arrays(t, q)
    q[2, 3] = limits.position_upper[3] + 0.02
    with pytest.raises(ValueError, match="sample index 2, column q4"):
        Demonstration.from_arrays(t, q)


def test_contacts_must_belong_to_the_recording():
    demo = make_demo(contacts=False)
    good = ContactTransition(3, demo.t[3], "touchdown", demo.q[3])
    with pytest.raises(ValueError, match="index 60 is outside"):
        demo.with_contacts([dataclasses.replace(good, index=60)])
    with pytest.raises(ValueError, match="use add_contact"):
        demo.with_contacts([dataclasses.replace(good, time=demo.t[4])])
    with pytest.raises(ValueError, match="carries a q"):
        demo.with_contacts([dataclasses.replace(good, q=demo.q[4])])
    with pytest.raises(ValueError, match="ContactTransition"):
        demo.with_contacts([(3, "touchdown")])
    assert demo.with_contacts([good]).contacts == (good,)


def _vector_log(times, data):
    from pydrake.systems.primitives import VectorLog

    log = VectorLog(data.shape[0])
    for time, column in zip(times, data.T):
        log.AddData(time, column)
    return log


def test_from_vector_logs():
    demo = make_demo(contacts=False)
    state = _vector_log(demo.t, np.hstack([demo.q, demo.dq]).T)
    torque = _vector_log(demo.t, demo.tau.T)
    wrench = _vector_log(demo.t, demo.wrench.T)
    built = Demonstration.from_vector_logs(state, torque_log=torque,
                                           wrench_log=wrench)
    assert_same(built, demo)
    assert built.meta == {"source": "drake VectorLog"}
    only_state = Demonstration.from_vector_logs(state, meta={"x": 1})
    assert only_state.tau is None and only_state.wrench is None
    assert only_state.meta == {"x": 1}


def test_from_vector_logs_errors_and_repeated_times():
    demo = make_demo(contacts=False)
    state = _vector_log(demo.t, np.hstack([demo.q, demo.dq]).T)
    with pytest.raises(ValueError, match="state_log: expected 14 rows"):
        Demonstration.from_vector_logs(_vector_log(demo.t, demo.q.T))
    with pytest.raises(ValueError, match="torque_log: its sample times"):
        Demonstration.from_vector_logs(
            state, torque_log=_vector_log(demo.t + 1e-4, demo.tau.T))
    with pytest.raises(ValueError, match="wrench_log: expected a pydrake"):
        Demonstration.from_vector_logs(state, wrench_log=demo.wrench)
    times = np.concatenate([[demo.t[0]], demo.t])
    data = np.hstack([demo.q[:1], demo.dq[:1] + 1.0])
    logged = np.vstack([data, np.hstack([demo.q, demo.dq])]).T
    with pytest.warns(UserWarning, match="dropped 1 samples"):
        built = Demonstration.from_vector_logs(_vector_log(times, logged))
    assert_same(built, dataclasses.replace(demo, tau=None, wrench=None))


# -- files ------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
@pytest.mark.parametrize("channels", [("dq", "tau", "wrench"), ()])
def test_round_trip_is_lossless(tmp_path, suffix, channels):
    demo = make_demo(channels=channels)
    path = demo.save(tmp_path / f"demo{suffix}")
    loaded = load_demonstration(path)
    assert_same(loaded, demo)
    assert loaded.meta == {"operator": "A", "trial": 3, "gains": [1.0, 2.0]}
    # Saving what was loaded gives the same bytes.
    again = loaded.save(tmp_path / f"again{suffix}")
    if suffix == ".csv":
        assert again.read_bytes() == path.read_bytes()


def test_csv_stays_readable_by_numpy(tmp_path):
    demo = make_demo()
    path = demo.save(tmp_path / "demo.csv")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(
        table, np.hstack([demo.t[:, None], demo.q, demo.dq, demo.tau,
                          demo.wrench]))
    named = np.genfromtxt(path, delimiter=",", names=True)
    assert named.dtype.names[:3] == ("t", "q1", "q2")
    np.testing.assert_array_equal(named["fz"], demo.wrench[:, 2])


def _franka_table(demo, t_ns):
    """A libfranka-style log of ``demo`` (written with numpy, not by us)."""
    return np.hstack([t_ns[:, None].astype(float), demo.q, demo.dq,
                      demo.tau, demo.wrench, demo.q + 0.01])


@pytest.mark.parametrize("style", ["underscore", "bracket", "rostopic"])
def test_libfranka_headers_in_nanoseconds(tmp_path, style):
    demo = make_demo(contacts=False)
    t_ns = 1_700_000_000_123_456_789 + np.arange(N, dtype=np.int64) * 1_000_000
    names = {
        "underscore": (["time"], "q_{}", "dq_{}", "tau_J_{}",
                       "O_F_ext_hat_K_{}", "q_d_{}"),
        "bracket": (["time"], "q[{}]", "dq[{}]", "tau_J[{}]",
                    "O_F_ext_hat_K[{}]", "q_d[{}]"),
        "rostopic": (["%time"], "field.q{}", "field.dq{}", "field.tau_J{}",
                     "field.O_F_ext_hat_K{}", "field.q_d{}"),
    }[style]
    header = names[0] + [names[1].format(i) for i in range(7)] + \
        [names[2].format(i) for i in range(7)] + \
        [names[3].format(i) for i in range(7)] + \
        [names[4].format(i) for i in range(6)] + \
        [names[5].format(i) for i in range(7)]
    values = _franka_table(demo, t_ns)
    lines = [",".join(header)] + [
        ",".join([str(int(ns))] + [f"{x:.17g}" for x in row[1:]])
        for ns, row in zip(t_ns, values)]
    path = tmp_path / "franka.csv"
    path.write_text("\n".join(lines) + "\n")
    loaded = load_demonstration(path, time_unit="ns")
    np.testing.assert_array_equal(loaded.t, (t_ns - t_ns[0]) * 1e-9)
    assert loaded.meta["time_origin_ns"] == int(t_ns[0])
    assert len(loaded.meta["ignored_columns"]) == 7  # q_d_*
    for name in ("q", "dq", "tau", "wrench"):
        np.testing.assert_array_equal(getattr(loaded, name),
                                      getattr(demo, name))


def test_semicolon_separated_seconds_log(tmp_path):
    demo = make_demo(channels=("wrench",), contacts=False)
    header = ["t"] + [f"q{i}" for i in range(1, 8)] + \
        ["fx", "fy", "fz", "mx", "my", "mz"]
    rows = np.hstack([demo.t[:, None], demo.q, demo.wrench])
    path = tmp_path / "semicolon.csv"
    np.savetxt(path, rows, delimiter=";", header=";".join(header),
               comments="", fmt="%.17g")
    loaded = load_demonstration(path)
    assert_same(loaded, demo)


def test_exact_duplicate_rows_are_dropped_with_a_warning(tmp_path):
    demo = make_demo(contacts=False)
    path = demo.save(tmp_path / "demo.csv")
    lines = path.read_text().splitlines()
    lines = lines[:6] + [lines[5], lines[5]] + lines[6:20] + [lines[19]] + \
        lines[20:]
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match="dropped 3 exact duplicate rows"):
        loaded = load_demonstration(path)
    assert_same(loaded, demo)


def test_save_is_atomic(tmp_path, monkeypatch):
    demo = make_demo()
    path = demo.save(tmp_path / "demo.npz")
    before = path.read_bytes()

    def fail(handle, **arrays):
        handle.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", fail)
    with pytest.raises(OSError, match="disk full"):
        make_demo(seed=1).save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.npz"]


def test_save_errors(tmp_path):
    demo = make_demo()
    with pytest.raises(ValueError, match="unknown recording format '.txt'"):
        demo.save(tmp_path / "demo.txt")
    with pytest.raises(ValueError, match="meta: cannot be saved as JSON"):
        dataclasses.replace(demo, meta={"when": object()}).save(
            tmp_path / "demo.csv")
    with pytest.raises(ValueError, match="does not exist"):
        demo.save(tmp_path / "missing" / "demo.csv")
    assert list(tmp_path.iterdir()) == []


def _csv(header, rows, footer=()):
    return "\n".join([",".join(header)] +
                     [",".join(str(x) for x in row) for row in rows] +
                     list(footer)) + "\n"


HEADER = ["t"] + [f"q{i}" for i in range(1, 8)]


def _rows(n=8):
    return [[f"{k * 1e-3:.3f}"] + [repr(float(x)) for x in robot.FR3_READY_Q]
            for k in range(n)]


def _edit(rows, line, column, value):
    """``rows`` with the cell at file ``line`` (header = 1) replaced."""
    rows = [list(r) for r in rows]
    rows[line - 2][column] = value
    return rows


# (id, file name, content, pattern): the message names the line (header =
# line 1) and the column where there is one.
BAD_FILES = [
    ("missing time", "a.csv", _csv(HEADER[1:], [r[1:] for r in _rows()]),
     r"line 1: missing time column"),
    ("missing q", "a.csv", _csv(["t"], [r[:1] for r in _rows()]),
     r"missing joint position columns"),
    ("q count", "a.csv", _csv(HEADER[:-1], [r[:-1] for r in _rows()]),
     r"wrong number of joint position columns: found 'q1'.*'q6'"),
    ("dq count", "a.csv", _csv(HEADER + ["dq1", "dq2"],
                               [r + ["0", "0"] for r in _rows()]),
     r"wrong number of joint velocity columns: found 'dq1', 'dq2'"),
    ("ambiguous time", "a.csv", _csv(["time"] + HEADER,
                                     [r[:1] + r for r in _rows()]),
     r"ambiguous time columns 'time', 't'"),
    ("field count", "a.csv", _csv(HEADER, _rows()[:3] + [_rows()[3][:-1]] +
                                  _rows()[4:]),
     r"line 5: expected 8 fields \(as in the header\), found 7"),
    ("not a number", "a.csv", _csv(HEADER, _edit(_rows(), 3, 2, "abc")),
     r"line 3, column 'q2': 'abc' is not a number"),
    ("empty cell", "a.csv", _csv(HEADER, _edit(_rows(), 4, 5, "")),
     r"line 4, column 'q5': empty cell"),
    ("nan", "a.csv", _csv(HEADER, _edit(_rows(), 5, 3, "nan")),
     r"line 5, column 'q3': value is nan"),
    ("inf", "a.csv", _csv(HEADER, _edit(_rows(), 6, 0, "inf")),
     r"line 6, column 't': value is inf"),
    ("backwards", "a.csv", _csv(HEADER, _edit(_rows(), 6, 0, "0.0025")),
     r"line 6, column 't': time goes backwards"),
    ("repeats", "a.csv", _csv(HEADER, _edit(_edit(_rows(), 6, 0, "0.003"),
                                            6, 1, "0.1")),
     r"line 6, column 't': time repeats"),
    ("too few", "a.csv", _csv(HEADER, _rows(3)), r"at least 4 samples"),
    ("joint limit", "a.csv", _csv(HEADER, _edit(_rows(), 3, 4, "0.5")),
     r"line 3, column 'q4': joint 4 is 0.5 rad, outside the FR3 limits"),
    # Not integers, so not taken for nanoseconds by time_unit="auto".
    ("nanoseconds", "a.csv", _csv(HEADER, [[str(k * 1_000_000 + 0.25)]
                                           + r[1:]
                                           for k, r in enumerate(_rows())]),
     r"time column is in nanoseconds, use time_unit='ns'"),
    ("annotation json", "a.csv", _csv(HEADER, _rows(),
                                      ["# kinteach contact {time: 1}"]),
     r"line 10: cannot read the contact annotation"),
    ("annotation time", "a.csv", _csv(HEADER, _rows(), [
        '# kinteach contact {"time": 3.0, "kind": "touchdown"}']),
     r"line 10: contact time: 3.0 s is outside the recording"),
    ("annotation kind", "a.csv", _csv(HEADER, _rows(), [
        '# kinteach contact {"time": 0.002, "kind": "impact"}']),
     r"line 10: kind: must be 'touchdown' or 'liftoff'"),
    ("empty", "a.csv", "\n# nothing\n", r"the file is empty"),
    ("binary", "a.csv", b"\xff\xfe\x00\x81", r"not a text \(UTF-8\) CSV"),
    ("suffix", "a.txt", "t,q1\n", r"unknown recording format '.txt'"),
    ("bad npz", "a.npz", b"not a zip file", r"cannot read it as a .npz"),
]


def write_bad_file(folder: pathlib.Path, case) -> pathlib.Path:
    _, name, content, _ = case
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


@pytest.mark.parametrize("case", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_file_validation(tmp_path, case):
    path = write_bad_file(tmp_path, case)
    with pytest.raises(ValueError, match=case[3]):
        load_demonstration(path)


def test_good_rows_of_the_bad_file_table_load():
    """The table's base file is valid (so each case fails for its reason)."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "ok.csv"
        path.write_text(_csv(HEADER, _rows(), [
            '# kinteach contact {"time": 0.0021, "kind": "touchdown"}',
            "# a comment of the lab's own"]))
        demo = load_demonstration(path)
    assert demo.num_samples == 8
    assert demo.contacts[0].index == 2 and demo.contacts[0].normal is None


def test_other_load_errors(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        load_demonstration(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="time_unit: expected 'auto', 's' or 'ns'"):
        load_demonstration(tmp_path / "missing.csv", time_unit="ms")
    path = make_demo().save(tmp_path / "demo.npz")
    with pytest.raises(ValueError, match="time_unit applies to .csv"):
        load_demonstration(path, time_unit="ns")
    np.savez(tmp_path / "foreign.npz", t=np.zeros(3))
    with pytest.raises(ValueError, match="not a kinteach recording"):
        load_demonstration(tmp_path / "foreign.npz")


def test_no_warning_for_clean_files(tmp_path):
    path = make_demo().save(tmp_path / "demo.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_demonstration(path)
