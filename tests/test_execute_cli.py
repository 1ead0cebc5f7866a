"""`kinteach execute`: simulate a trajectory CSV; bad input exits 2."""

import json
import subprocess
import sys

import numpy as np
from scipy.interpolate import CubicSpline

from kinteach_drake import robot
from kinteach_drake.plan import Trajectory


def kinteach(*args):
    return subprocess.run([sys.executable, "-m", "kinteach_drake.cli", *args],
                          capture_output=True, text=True, timeout=300)


def test_executes_a_trajectory_and_writes_its_summary(tmp_path):
    t = np.arange(1001) / 1000.0
    q = robot.FR3_READY_Q + 0.2 * np.sin(np.pi * t)[:, None] ** 2
    spline = CubicSpline(t, q, axis=0)
    Trajectory(t=t, q=q, dq=spline(t, 1), ddq=spline(t, 2)).save_csv(
        tmp_path / "traj.csv")
    result = kinteach("execute", str(tmp_path / "traj.csv"), "--environment",
                      "none", "--out", str(tmp_path / "run"))
    assert result.returncode == 0, result.stderr
    assert "tracking RMS" in result.stdout
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["tracking_rms_rad"] < 2e-3
    assert summary["touchdowns"] == []


def test_bad_input_is_one_line_exit_2(tmp_path):
    (tmp_path / "bad.csv").write_text("t,q1\n0,1\n")
    for args in (["execute", str(tmp_path / "none.csv")],
                 ["execute", str(tmp_path / "bad.csv")],
                 ["execute", str(tmp_path / "bad.csv"), "--settle", "-1"]):
        result = kinteach(*args)
        assert result.returncode == 2, args
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.stderr, lines
