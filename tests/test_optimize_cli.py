"""``kinteach optimize``: recording → trajectory.csv, summary.json, topp.png,
and every bad setting as exit code 2 with one line (in-process through
``cli.main``)."""

import dataclasses
import json

import numpy as np
import pytest

from kinteach_drake import robot
from kinteach_drake.plan import load_trajectory_csv
from kinteach_drake.record import Demonstration, add_contact


@pytest.fixture
def kinteach(run_kinteach_in_process):
    return lambda *args: run_kinteach_in_process("optimize", *args)


def synthetic_demo():
    """3 s at 1 kHz from rest to rest; the wrench steps to 8 N along +z
    between 1.0 s and 2.0 s (10 ms ramps): one touch-down, one lift-off."""
    t = np.arange(0.0, 3.0, 1e-3)
    ramp = (1 - np.cos(np.pi * t / t[-1])) / 2
    wiggle = np.sin(2 * np.pi * t / t[-1])
    q = robot.FR3_READY_Q + ramp[:, None] * np.array(
        [0.5, -0.3, 0.4, 0.4, -0.5, 0.3, 0.6]) + 0.1 * wiggle[:, None] * \
        np.array([0.3, 0.5, -0.4, 0.2, 0.6, -0.3, 0.2])
    wrench = np.zeros((t.size, 6))
    wrench[:, 2] = 8.0 * np.clip((t - 1.0) / 0.01, 0, 1) * \
        np.clip((2.0 - t) / 0.01, 0, 1)
    return Demonstration.from_arrays(t, q, wrench=wrench)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recording")
    return synthetic_demo().save(folder / "wipe.npz")


def test_writes_reference_summary_and_plot(kinteach, recording, tmp_path):
    out = tmp_path / "out"
    code, stdout, err = kinteach(recording, "--out", out, "--points", 150,
                                 "--contact-speed", 0.02)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "summary.json", "topp.png", "trajectory.csv"]
    summary = json.loads((out / "summary.json").read_text())
    traj = load_trajectory_csv(out / "trajectory.csv")
    np.testing.assert_allclose(np.diff(traj.t), 1e-3, rtol=1e-9)
    assert summary["samples"] == traj.t.size
    assert summary["executed_duration_s"] == pytest.approx(traj.t[-1])
    assert summary["traversal_time_s"] <= traj.t[-1] < \
        summary["traversal_time_s"] + 1e-3
    assert summary["teaching_duration_s"] == pytest.approx(2.999)
    assert summary["speedup"] == pytest.approx(
        2.999 / summary["traversal_time_s"])
    assert summary["contacts_source"] == "detected"
    assert [c["kind"] for c in summary["contacts"]] == ["touchdown",
                                                        "liftoff"]
    for contact, time in zip(summary["contacts"], (1.0, 2.0)):
        assert abs(contact["time_s"] - time) < 0.01
        np.testing.assert_allclose(contact["normal"], [0, 0, 1], atol=1e-6)
        assert contact["approach_speed_reference_mps"] <= 0.02 * 1.01
    # the default fr3 limits, checked on the 1 kHz stream (kinteach check)
    assert summary["limits"]["preset"] == "fr3"
    assert summary["profile"] == "smooth"
    assert summary["check"]["passed"] and summary["check"]["worst_ratio"] <= 1
    for name in ("position", "velocity", "acceleration", "jerk", "torque",
                 "torque_rate", "contact_speed"):
        assert summary["check"][name]["worst_ratio"] <= 1.0, name
    assert summary["max_joint_velocity_ratio"] <= 1.0
    assert summary["max_torque_ratio"] <= 1.0
    assert summary["status"] == "optimal" and summary["solver"] == "clarabel"
    assert np.max(np.abs(traj.dq) / robot.GetFr3Limits().velocity) <= 1.0
    # the stream's own finite differences (independent of the check)
    acc = np.diff(traj.q, 2, axis=0) / 1e-6
    assert np.max(np.abs(acc)) <= robot.GetFr3Limits().acceleration[0]
    jerk = np.diff(traj.q, 3, axis=0) / 1e-9
    assert np.max(np.abs(jerk)) <= robot.GetFr3Limits().jerk[0]
    assert (out / "topp.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "speed-up" in stdout


def test_annotated_contacts_win_and_limits_are_used(kinteach, tmp_path):
    demo = add_contact(synthetic_demo(), 1.5, "touchdown", normal=[0, 0, 1])
    recording = demo.save(tmp_path / "annotated.csv")
    velocity = [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
    code, _, err = kinteach(recording, "--out", tmp_path / "o", "--points",
                            300, "--limits", "paper", "--velocity-limits",
                            *velocity, "--objective", "time",
                            "--contact-speed", 0.05)
    assert code == 0, err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["contacts_source"] == "annotated"
    assert [c["kind"] for c in summary["contacts"]] == ["touchdown"]
    assert summary["limits"]["velocity_rad_s"] == velocity
    assert summary["objective"] == "time"
    assert summary["profile"] == "bang-bang"
    assert summary["limits"]["jerk_rad_s3"] is None
    traj = load_trajectory_csv(tmp_path / "o" / "trajectory.csv")
    assert np.max(np.abs(traj.dq) / velocity) <= 1.0


def test_a_plan_that_fails_the_check_leaves_no_files(kinteach, recording,
                                                     tmp_path, monkeypatch):
    """The check runs on the stream optimize would write; here it checks
    against velocity limits half those planned with, so the real stream
    violates them: exit 1, the violation named, nothing written."""
    from kinteach_drake import execute

    real = execute.check_trajectory

    def stricter(trajectory, limits, **kwargs):
        return real(trajectory, dataclasses.replace(
            limits, velocity=0.5 * limits.velocity), **kwargs)

    monkeypatch.setattr(execute, "check_trajectory", stricter)
    code, _, err = kinteach(recording, "--out", tmp_path / "o", "--points",
                            150)
    assert code == 1
    assert "velocity" in err and "nothing written" in err
    assert not (tmp_path / "o").exists() or not any(
        (tmp_path / "o").iterdir())


@pytest.mark.parametrize("extra, match", [
    (["--contact-speed", "0"], "contact_speed: a limit of 0"),
    (["--contact-speed", "-1"], "--contact-speed: must be ≥ 0"),
    (["--velocity-limits", "1", "1", "1", "-1", "1", "1", "1"],
     "--velocity-limits: limits must be finite and > 0"),
    (["--torque-limits", "87", "0.1", "87", "87", "12", "12", "12"],
     "torque: the limit of joint 2"),
    (["--solver", "osqp", "--objective", "time", "--limits", "paper"],
     "OSQP cannot solve"),
    (["--objective", "time"], "--objective: time"),
    (["--tcp-speed", "0"], "--tcp-speed: must be > 0"),
    (["--points", "2"], "--points"),
    (["--contact-neighbors", "-1"], "--contact-neighbors"),
    (["--rate", "0"], "--rate"),
])
def test_bad_settings_exit_2_with_one_line(kinteach, recording, tmp_path,
                                           extra, match):
    code, _, err = kinteach(recording, "--out", tmp_path / "o", *extra)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert match in lines[0]
    assert not (tmp_path / "o" / "trajectory.csv").exists()


def test_missing_recording_exits_2(kinteach, tmp_path):
    code, _, err = kinteach(tmp_path / "none.npz", "--out", tmp_path / "o")
    assert code == 2 and "no such file" in err


def test_help_shows_units_and_defaults(kinteach):
    code, out, _ = kinteach("--help")
    assert code == 0
    text = " ".join(out.split())
    for needle in ("rad/s", "N·m", "m/s", "(default: 350)",
                   "(default: lp)", "(default: clarabel)",
                   "(default: 1000.0)", "Hz"):
        assert needle in text


def test_check_passes_optimize_output_and_fails_a_spoiled_one(
        recording, tmp_path, run_kinteach_in_process):
    """``kinteach check`` on what optimize wrote: exit 0, every quantity
    and both contacts (from the summary beside it) listed; the same stream
    with one command moved by 1 mrad: exit 1, its acceleration and jerk
    flagged and the worst violation named at that time."""
    out = tmp_path / "out"
    code, _, err = run_kinteach_in_process(
        "optimize", recording, "--out", out, "--points", 150,
        "--contact-speed", 0.02)
    assert code == 0, err
    code, stdout, err = run_kinteach_in_process("check",
                                                out / "trajectory.csv")
    assert code == 0, err
    for name in ("position", "velocity", "acceleration", "jerk", "torque",
                 "torque_rate", "contact_speed"):
        assert name in stdout
    assert "contacts: 2 from" in stdout and "every ratio ≤ 1" in stdout
    text = (out / "trajectory.csv").read_text().splitlines()
    row = text[501].split(",")
    row[3] = repr(float(row[3]) + 1e-3)  # q3 at t = 0.5 s
    text[501] = ",".join(row)
    spoiled = tmp_path / "spoiled.csv"
    spoiled.write_text("\n".join(text) + "\n")
    code, stdout, _ = run_kinteach_in_process(
        "check", spoiled, "--summary", out / "summary.json")
    assert code == 1
    flagged = [line.split()[0] for line in stdout.splitlines()
               if line.endswith("VIOLATED")]
    assert "acceleration" in flagged and "jerk" in flagged
    assert "joint 3" in stdout.split("VIOLATED:")[1]
    assert "t = 0.50" in stdout.split("VIOLATED:")[1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["check"]["passed"]
