"""`kinteach execute`: simulate a trajectory CSV; bad input exits 2
(in-process through ``cli.main``)."""

import json

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from kinteach_drake import robot
from kinteach_drake.plan import Trajectory


@pytest.fixture
def kinteach(run_kinteach_in_process):
    return run_kinteach_in_process


def test_executes_a_trajectory_and_writes_its_summary(kinteach, tmp_path):
    t = np.arange(1001) / 1000.0
    q = robot.FR3_READY_Q + 0.2 * np.sin(np.pi * t)[:, None] ** 2
    spline = CubicSpline(t, q, axis=0)
    Trajectory(t=t, q=q, dq=spline(t, 1), ddq=spline(t, 2)).save_csv(
        tmp_path / "traj.csv")
    code, out, err = kinteach("execute", str(tmp_path / "traj.csv"),
                              "--environment", "none",
                              "--out", str(tmp_path / "run"))
    assert code == 0, err
    assert "tracking RMS" in out
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["tracking_rms_rad"] < 2e-3
    assert summary["touchdowns"] == []


def test_bad_input_is_one_line_exit_2(kinteach, tmp_path):
    (tmp_path / "bad.csv").write_text("t,q1\n0,1\n")
    for args in (["execute", str(tmp_path / "none.csv")],
                 ["execute", str(tmp_path / "bad.csv")],
                 ["execute", str(tmp_path / "bad.csv"), "--settle", "-1"]):
        code, _, err = kinteach(*args)
        assert code == 2, args
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, lines
