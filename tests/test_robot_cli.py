"""`kinteach robot teach` and `kinteach robot execute` (in-process through
``cli.main``), against the simulated FR3; the only address contacted is
127.0.0.1, where nothing listens."""

import json
import time

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from kinteach_drake import hardware, robot, teach
from kinteach_drake.plan import Trajectory
from kinteach_drake.record import load_demonstration


@pytest.fixture
def kinteach(run_kinteach_in_process):
    return run_kinteach_in_process


@pytest.fixture
def plan_csv(tmp_path):
    return minimum_jerk_plan(tmp_path / "plan.csv", 0.8)


@pytest.fixture
def surfaces_json(tmp_path):
    path = tmp_path / "surfaces.json"
    hardware.save_surfaces(path, [teach.pipe_surface()])
    return path


def test_execute_on_the_simulated_fr3(kinteach, plan_csv, tmp_path):
    code, out, err = kinteach("robot", "execute", plan_csv, "--robot", "sim",
                              "--environment", "none", "--out",
                              tmp_path / "run")
    assert code == 0, err
    assert "every ratio ≤ 1" in out and "tracking RMS" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["ended"] == "finished" and summary["error"] is None
    assert summary["tracking"]["rms_rad"] < 1e-3
    demo = load_demonstration(tmp_path / "run" / "recording.npz")
    assert set(demo.channels) == {"q", "dq", "tau", "wrench", "tau_ext"}
    # the robot ends where the plan ends
    np.testing.assert_allclose(demo.q[-1], robot.FR3_READY_Q + 0.15,
                               atol=2e-3)


def minimum_jerk_plan(path, duration, amplitude=0.15):
    t = np.arange(int(round(duration * 1000)) + 1) / 1000.0
    tau = t / t[-1]
    s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
    q = robot.FR3_READY_Q + amplitude * s[:, None]
    spline = CubicSpline(t, q, axis=0)
    Trajectory(t=t, q=q, dq=spline(t, 1), ddq=spline(t, 2)).save_csv(path)
    return path


def test_a_plan_that_fails_the_check_is_not_executed(kinteach, tmp_path):
    # 0.1 s for 0.15 rad: a peak acceleration of 87 rad/s² (limit 10)
    fast = minimum_jerk_plan(tmp_path / "fast.csv", 0.1)
    code, out, err = kinteach("robot", "execute", fast, "--robot", "sim",
                              "--out", tmp_path / "run")
    assert code == 1
    assert "VIOLATED" in out and "fails kinteach check" in out
    assert not (tmp_path / "run" / "recording.npz").exists()


@pytest.mark.parametrize("command", ["teach", "execute"])
def test_nothing_listening_at_the_address_is_one_clear_line(
        kinteach, plan_csv, surfaces_json, tmp_path, command):
    args = (["robot", "teach", "--surfaces", surfaces_json, "--out",
             tmp_path / "r.npz"] if command == "teach" else
            ["robot", "execute", plan_csv, "--out", tmp_path / "run"])
    started = time.perf_counter()
    code, out, err = kinteach(*args, "--robot", "127.0.0.1")
    assert time.perf_counter() - started < 5.0 + (
        4.0 if command == "execute" else 0.0)  # + kinteach check's time
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "127.0.0.1" in lines[0] and "Traceback" not in err


def test_the_connection_error_itself_is_fast(kinteach, surfaces_json,
                                             tmp_path):
    started = time.perf_counter()
    kinteach("robot", "teach", "--surfaces", surfaces_json, "--out",
             tmp_path / "r.npz", "--robot", "127.0.0.1")
    assert time.perf_counter() - started < 5.0


def test_teach_on_the_simulated_fr3_saves_every_channel(kinteach,
                                                        surfaces_json,
                                                        tmp_path):
    out = tmp_path / "taught.npz"
    code, text, err = kinteach("robot", "teach", "--robot", "sim",
                               "--surfaces", surfaces_json, "--out", out,
                               "--duration", "0.3")
    assert code == 0, err
    assert "Stop teaching" in text
    demo = load_demonstration(out)
    assert set(demo.channels) == {"q", "dq", "tau", "wrench", "tau_ext"}
    assert demo.num_samples == 301
    assert demo.meta["ended"] == "finished"


@pytest.mark.parametrize("content,words", [
    ("[1, 2]", "surfaces"),
    ('{"surfaces": [{"kind": "torus"}]}', "unknown kind"),
    ('{"surfaces": [{"kind": "sphere"}]}', "missing 'center'"),
    ('{"surfaces": [{"kind": "sphere", "center": [0.5, 0, 0.1], '
     '"radius": -1}]}', "radius"),
    ('{"surfaces": [{"kind": "box", "center": [0.5, 0, 0.1], '
     '"size": [0.1, 0.1, 0.1], "rpy": [0, 0, 0]}]}', "unknown field 'rpy'"),
    ('{"surfaces": [{"kind": "sphere", "name": "a", "center": [0.5, 0, 0.1], '
     '"radius": 0.05}, {"kind": "sphere", "name": "a", "center": '
     '[0.3, 0, 0.1], "radius": 0.05}]}', "name must be a new"),
    ('{"surfaces": [{"kind": "hyperplane", "normal": [0, 0, 2], '
     '"point": [0, 0, 0]}]}', "normal"),
    ('{"surfaces": [{"kind": "hyperplane", "normal": [0, 0, 1]}]}',
     "point"),
    ("not json", "not JSON"),
])
def test_bad_surfaces_files_are_one_line(kinteach, tmp_path, content,
                                         words):
    path = tmp_path / "s.json"
    path.write_text(content)
    code, _, err = kinteach("robot", "teach", "--robot", "sim", "--surfaces",
                            path, "--out", tmp_path / "r.npz")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--surfaces" in lines[0] and \
        words in lines[0], lines


def test_bad_options_are_one_line(kinteach, plan_csv, surfaces_json,
                                  tmp_path):
    for args in (
            ["robot", "teach", "--robot", "sim", "--surfaces", surfaces_json,
             "--out", tmp_path / "r.txt"],
            ["robot", "teach", "--robot", "sim", "--surfaces", surfaces_json,
             "--out", tmp_path / "r.npz", "--p-ths", "-1"],
            ["robot", "teach", "--robot", "", "--surfaces", surfaces_json,
             "--out", tmp_path / "r.npz"],
            ["robot", "execute", plan_csv, "--robot", "sim",
             "--collision-scale", "0"],
            ["robot", "execute", tmp_path / "missing.csv", "--robot", "sim"]):
        code, _, err = kinteach(*args)
        assert code == 2, args
        assert len(err.strip().splitlines()) == 1, (args, err)


def test_surfaces_round_trip(tmp_path):
    path = tmp_path / "s.json"
    hardware.save_surfaces(path, [teach.pipe_surface(),
                                  teach.table_surface()])
    loaded, scene = hardware.load_surfaces(path)
    assert scene == ()
    for a, b in zip(loaded, [teach.pipe_surface(), teach.table_surface()]):
        np.testing.assert_array_equal(a.normal, b.normal)
        np.testing.assert_array_equal(a.point, b.point)
