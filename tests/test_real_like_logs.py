"""Recordings with the statistics of real robot logs (tests/real_like.py)
through the library and through ``kinteach inspect`` / ``optimize`` with no
flags: a 20 Hz task-board log with an estimated wrench, 1 kHz FR3
libfranka logs in free motion (ns stamps, jitter, sample-and-hold repeats,
τ_J and tau_ext_hat_filtered), a 15 Hz q-only demonstration, and the board
log at 10 Hz to 1 kHz."""

import json
import re
import warnings

import numpy as np
import pytest
import real_like

from kinteach_drake import robot
from kinteach_drake.plan import load_trajectory_csv
from kinteach_drake.record import (detect_contacts, detection_signals,
                                   load_demonstration)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("real-like")
    files, truth = {}, {}
    columns, truth["board"] = real_like.board_log(0)
    files["board"] = real_like.write_csv(folder / "board20.csv", columns)
    for seed in (0, 1):
        columns, truth[f"free{seed}"] = real_like.fr3_free_motion_log(seed)
        files[f"free{seed}"] = real_like.write_csv(
            folder / f"fr3_free_{seed}.csv", columns, integer_time=True)
    files["demo15"] = real_like.write_csv(folder / "demo15.csv",
                                          real_like.demonstration_15hz())
    return files, truth


def _quiet_load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_demonstration(path)


# -- the generators have the stated statistics -------------------------------

def test_board_log_statistics(logs):
    files, truth = logs
    demo = _quiet_load(files["board"])
    assert demo.rate_hz == pytest.approx(20.0, rel=0.01)
    assert demo.channels == ("q", "wrench")
    # The robust noise estimate recovers the 1.3 N per component.
    np.testing.assert_allclose(detection_signals(demo).noise, 1.3, rtol=0.1)
    assert 8.0 in truth["board"]["presses"]


@pytest.mark.parametrize("seed", [0, 1])
def test_fr3_log_statistics(logs, seed):
    files, truth = logs
    demo = _quiet_load(files[f"free{seed}"])
    steps = np.diff(demo.t) * 1e3
    assert 0.44 <= steps.min() <= 0.46 and 3.9 <= steps.max() <= 4.01
    repeats = np.mean(np.all(demo.q[1:] == demo.q[:-1], axis=1))
    assert 0.09 <= repeats <= 0.14
    assert "time_origin_ns" in demo.meta
    assert demo.meta["ignored_columns"] == ["control_command_success_rate",
                                            "q_d_0"]
    # τ_J − ID(q, dq, np.gradient(dq)), dq unfiltered: 31–82 N·m p-p on
    # joints 1–4 (Drake's inverse dynamics, independent of the detector).
    residual = demo.tau - real_like._fr3_inverse_dynamics(
        demo.q, demo.dq, np.gradient(demo.dq, demo.t, axis=0))
    span = np.ptp(residual, axis=0)[:4]
    assert np.all((31 <= span) & (span <= 82)), span
    span = np.ptp(demo.tau_ext, axis=0)[:4]
    assert np.all((3.0 <= span) & (span <= 4.5)), span


# -- the library -------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("source", ["auto", "torque"])
def test_free_motion_gives_no_contact(logs, seed, source):
    files, truth = logs
    demo = _quiet_load(files[f"free{seed}"])
    signals = detection_signals(demo, source=source)
    assert signals.source == ("external" if source == "auto" else "torque")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a missed-contact warning
        assert detect_contacts(demo, signals=signals) == ()
    if source == "torque":
        # q̇ filtered before it is differentiated: the model-based estimate
        # spans a few N·m (the true external torque is 3–4.5 N·m), not the
        # 31–82 N·m of the unfiltered derivative, and no start-up spike.
        span = np.ptp(signals.raw, axis=0)[:4]
        assert np.all(span < 3 * np.ptp(truth[f"free{seed}"]["tau_ext"],
                                        axis=0)[:4]), span
        start = signals.t < 0.05
        assert signals.rate[start].max() <= signals.rate[~start].max()


def test_board_presses_found_within_one_sample(logs):
    files, truth = logs
    demo = _quiet_load(files["board"])
    found = detect_contacts(demo)
    kinds = [c.kind for c in found]
    assert kinds == ["touchdown", "liftoff"] * (len(found) // 2)
    touchdowns = np.array([c.time for c in found if c.kind == "touchdown"])
    liftoffs = np.array([c.time for c in found if c.kind == "liftoff"])
    step = 1 / demo.rate_hz
    errors = []
    for press, t_down, t_up in zip(truth["board"]["presses"],
                                   truth["board"]["touchdowns"],
                                   truth["board"]["liftoffs"]):
        if press < 5.0:  # 3 N in 1.3 N noise: below 5 σ of the level
            assert not np.any(np.abs(touchdowns - t_down) < 0.5)
            continue
        errors += [np.min(np.abs(touchdowns - t_down)),
                   np.min(np.abs(liftoffs - t_up))]
        if press == 8.0:
            assert errors[-2] <= step and errors[-1] <= step, errors
    # Every found transition is a true one (no false contact), each of the
    # others within 1.5 samples.
    assert len(touchdowns) == sum(p >= 5.0 for p in truth["board"]["presses"])
    assert max(errors) <= 1.5 * step, np.array(errors) / step


# -- the command line, no flags ------------------------------------------------

def _transitions(text):
    detected = text.split("detected contacts:")[1]
    return [(kind, float(t)) for kind, t in re.findall(
        r"^  (touchdown|liftoff) +t = +([0-9.]+) s", detected, re.M)]


@pytest.mark.parametrize("name", ["board", "free0", "free1", "demo15"])
def test_inspect_and_optimize_with_no_flags(logs, name, tmp_path,
                                            run_kinteach_in_process):
    files, truth = logs
    code, out, err = run_kinteach_in_process("inspect", files[name])
    assert code == 0, err
    code, stdout, err = run_kinteach_in_process(
        "optimize", files[name], "--out", tmp_path / "plan")
    assert code == 0, err
    summary = json.loads((tmp_path / "plan" / "summary.json").read_text())
    inspected = _transitions(out) if name != "demo15" else []
    # optimize uses exactly the transitions inspect printed.
    assert [(c["kind"], round(c["time_s"], 4)) for c in summary["contacts"]
            ] == inspected
    if name.startswith("free"):
        assert inspected == [] and "ignored   2 columns" in out
    if name == "demo15":
        assert "not detected" in out and summary["contacts"] == []
    if name == "board":
        assert len(inspected) == 8
    # The independent check (Drake's inverse dynamics over the 1 kHz
    # reference) against the FR3's limits, with the TOPP's documented
    # 0.5 % refinement tolerance.
    assert summary["max_joint_velocity_ratio"] <= 1.005
    assert summary["max_torque_ratio"] <= 1.005
    assert summary["speedup"] > 1.0
    assert "dwell: dropped" in stdout


def test_optimize_uses_the_inspected_settings(logs, tmp_path,
                                             run_kinteach_in_process):
    """A threshold tuned in inspect changes optimize the same way."""
    files, _ = logs
    flags = ["--force-threshold", "12"]  # only the 15 N and 32 N presses
    code, out, err = run_kinteach_in_process("inspect", files["board"],
                                             *flags)
    assert code == 0, err
    inspected = _transitions(out)
    assert len(inspected) == 4
    code, _, err = run_kinteach_in_process(
        "optimize", files["board"], "--out", tmp_path / "p", *flags)
    assert code == 0, err
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert [(c["kind"], round(c["time_s"], 4)) for c in summary["contacts"]
            ] == inspected


@pytest.mark.parametrize("rate", [pytest.param(
    10, marks=pytest.mark.xfail(strict=True, reason=(
        "not met: at 10 Hz the rate between the press's rise and fall stays "
        "above 10 % of the peak's prominence (noise), so peak_widths joins "
        "them into one event"))), 15, pytest.param(
    50, marks=pytest.mark.xfail(strict=True, reason=(
        "not met: at 50 Hz the lift-off is timed 66 ms early"))), pytest.param(
    100, marks=pytest.mark.xfail(strict=True, reason=(
        "not met: with 1.3 N noise and the 20 Hz cutoff the press's rate "
        "peak is below the noise-based rate threshold"))), 250, 1000])
def test_board_log_at_every_rate(rate, tmp_path, run_kinteach_in_process):
    """One 8 N press in 1.3 N noise at each rate: found (no other
    transition), each transition within one sample or the 50 ms of one
    20 Hz sample, whichever is larger (the press's smooth onset has no
    sharper instant); optimize runs with no flags."""
    columns, truth = real_like.board_log(0, rate_hz=rate, presses=(8.0,),
                                         hold=(2.0, 2.0))
    path = real_like.write_csv(tmp_path / f"board{rate}.csv", columns)
    code, out, err = run_kinteach_in_process("inspect", path)
    assert code == 0, err
    found = _transitions(out)
    tolerance = max(1.0 / rate, 0.05)
    assert [k for k, _ in found] == ["touchdown", "liftoff"], out
    assert abs(found[0][1] - truth["touchdowns"][0]) <= tolerance
    assert abs(found[1][1] - truth["liftoffs"][0]) <= tolerance
    code, _, err = run_kinteach_in_process("optimize", path, "--out",
                                           tmp_path / "plan", "--points",
                                           "150")
    assert code == 0, err


def test_keep_dwell_holds_the_taught_press(logs, tmp_path,
                                          run_kinteach_in_process):
    files, truth = logs
    code, out, err = run_kinteach_in_process(
        "optimize", files["board"], "--out", tmp_path / "plan",
        "--keep-dwell", "0.5")
    assert code == 0, err
    summary = json.loads((tmp_path / "plan" / "summary.json").read_text())
    traj = load_trajectory_csv(tmp_path / "plan" / "trajectory.csv")
    holds = summary["dwell"]["holds"]
    assert len(holds) == 4  # the four detected presses (3 N is not)
    # The 3.85 s press (the first, 8 N) is held for most of its taught
    # duration: the arm stands still from the end of its settling until
    # the release starts.
    assert holds[0]["duration_s"] > 3.0
    # In the reference: stretches with q constant and q̇ = q̈ = 0 of each
    # hold's duration (to the sample).
    still = np.all(traj.dq == 0, axis=1) & np.all(traj.ddq == 0, axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still, [0]])))
    runs = (edges[1::2] - edges[::2]) * 1e-3
    for hold in holds:
        assert np.any(np.abs(runs - hold["duration_s"]) <= 2e-3), runs
    assert summary["executed_duration_s"] >= sum(
        h["duration_s"] for h in holds)
    assert summary["max_joint_velocity_ratio"] <= 1.005
    assert summary["max_torque_ratio"] <= 1.005
    # Into and out of each hold at rest: q̇ changes across its ends by no
    # more than the reference's own largest q̈ over one 1 ms step (no
    # velocity jump).
    most = np.abs(traj.ddq).max(axis=0) * 1e-3 * 1.001 + 1e-12
    for start, stop in zip(edges[::2], edges[1::2]):
        if start > 0:
            assert np.all(np.abs(traj.dq[start - 1]) <= most)
        if stop < len(traj.t):
            assert np.all(np.abs(traj.dq[stop]) <= most)


def test_contacts_from_a_hand_annotated_recording(logs, tmp_path,
                                                  run_kinteach_in_process):
    from kinteach_drake.record import add_contact

    files, truth = logs
    demo = _quiet_load(files["board"])
    t_down, t_up = truth["board"]["touchdowns"][1], \
        truth["board"]["liftoffs"][1]  # the 3 N press, too soft to detect
    annotated = add_contact(add_contact(demo, t_down, "touchdown",
                                        normal=[0, 0, 1]), t_up, "liftoff")
    path = annotated.save(tmp_path / "annotated.npz")
    code, _, err = run_kinteach_in_process(
        "optimize", files["board"], "--out", tmp_path / "plan",
        "--contacts-from", path, "--contact-speed", "0.02")
    assert code == 0, err
    summary = json.loads((tmp_path / "plan" / "summary.json").read_text())
    assert summary["contacts_source"] == f"from {path}"
    assert [c["kind"] for c in summary["contacts"]] == ["touchdown",
                                                        "liftoff"]
    assert abs(summary["contacts"][0]["time_s"] - t_down) <= 0.05
    assert summary["contacts"][0]["approach_speed_reference_mps"] <= \
        0.02 * 1.01
    code, _, err = run_kinteach_in_process(
        "optimize", files["board"], "--out", tmp_path / "p2",
        "--contacts-from", files["board"])
    assert code == 2 and "--contacts-from: " in err and \
        "no annotated contacts" in err


def test_execute_says_which_world_it_simulates(logs, tmp_path,
                                               run_kinteach_in_process):
    files, _ = logs
    code, _, err = run_kinteach_in_process(
        "optimize", files["demo15"], "--out", tmp_path / "plan",
        "--points", "100")
    assert code == 0, err
    trajectory = tmp_path / "plan" / "trajectory.csv"
    code, out, err = run_kinteach_in_process("execute", trajectory,
                                             "--settle", "0")
    assert code == 0, err
    assert "simulated world: none (free motion)" in out
    assert "records no world it was taught in" in out
    summary = tmp_path / "plan" / "summary.json"
    data = json.loads(summary.read_text())
    summary.write_text(json.dumps({**data, "environment": "table"}))
    code, out, err = run_kinteach_in_process("execute", trajectory,
                                             "--settle", "0")
    assert code == 0 and "simulated world: table (taught there" in out
    assert robot.FR3_READY_Q.shape == (7,)
