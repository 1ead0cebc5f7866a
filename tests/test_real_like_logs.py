"""Recordings with the statistics of real robot logs (tests/real_like.py)
through the library and through ``kinteach inspect`` / ``optimize`` with no
flags: a 20 Hz task-board log with an estimated wrench, 1 kHz FR3
libfranka logs in free motion (ns stamps, jitter, sample-and-hold repeats,
τ_J and tau_ext_hat_filtered), a 15 Hz q-only demonstration, and the board
log at 10 Hz to 1 kHz (two seeds, presses of 3, 8 and 32 N)."""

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
    residual = demo.tau - robot.inverse_dynamics(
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


def _board_demo(seed, rate_hz, **kwargs):
    """A board log (real_like.board_log) as a Demonstration, with its
    truth."""
    return real_like.board_demo(seed, rate_hz=rate_hz, **kwargs)


def _on_ramps(found, truth, signals, *, timed=True):
    """{press index: (touch-down error, lift-off error) in samples} of the
    detected contacts, each matched to the press it overlaps; asserts that
    the transitions alternate, that each contact overlaps exactly one press
    (no false contact, none twice) and that each transition lies on its
    press's ramp (the rise for a touch-down, the fall for a lift-off)
    within two samples (where between two samples the ramp starts, and a
    sample of noise) or, if longer, the time the ramp takes to climb 3 σ
    of the sensor noise (below that, noise and ramp look alike); a press
    weaker than the level threshold (found on a noise peak, or by the rest
    test, whose timing the noise dominates: benchmarks/detection.py) only
    has to be overlapped (and every press, unless ``timed``). The bar of
    one sample is test_every_transition_within_one_sample."""
    kinds = [c.kind for c in found]
    assert kinds == ["touchdown", "liftoff"] * (len(found) // 2), found
    matched, false = real_like.match_presses(found, truth)
    assert false == 0, found
    dt = float(np.median(np.diff(signals.t)))
    noise = 3.0 * float(np.max(signals.noise))
    errors = {}
    for (p, pair), down, up in zip(matched.items(), found[::2],
                                   found[1::2]):
        start, end = truth["touchdowns"][p], truth["liftoffs"][p]
        rise, fall = truth["rises"][p], truth["falls"][p]
        force = truth["presses"][p]
        errors[p] = (pair[0] / dt, pair[1] / dt)
        if force < signals.level_threshold or not timed:
            continue
        slack = max(2 * dt, noise / force * rise)
        assert start - slack <= down.time <= start + rise + slack, (p, down)
        slack = max(2 * dt, noise / force * fall)
        assert end - fall - slack <= up.time <= end + slack, (p, up)
    return errors


@pytest.mark.parametrize("seed", [0, 1])
def test_board_presses_at_20_hz(seed):
    """The 20 Hz board log (presses of 8, 3, 15, 32 and 6 N in 1.3 N of
    noise), two seeds: the four presses of 6 N and more are found by the
    level departure, the 3 N press — below the level threshold (5 σ of the
    level-change noise of two level windows, ≈ 4 N here) — by the rest
    test (the arm stands while it presses), each transition of the four on
    its ramp (see _on_ramps), no other transition, none placed by the band
    (no warning)."""
    demo, truth = _board_demo(seed, 20.0)
    assert demo.rate_hz == pytest.approx(20.0, rel=0.01)
    signals = detection_signals(demo)
    assert 3.0 < signals.level_threshold < 6.0
    assert signals.rest_sigmas is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing placed by the band either
        found = detect_contacts(demo, signals=signals)
    errors = _on_ramps(found, truth, signals)
    assert sorted(truth["presses"][p] for p in errors) == [3.0, 6.0, 8.0,
                                                           15.0, 32.0], errors


@pytest.mark.parametrize("rate", [10, 15, 20, 50, 100, 250, 1000])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("press", [3.0, 8.0, 32.0])
def test_board_press_at_every_rate(rate, seed, press):
    """One press of 3, 8 or 32 N (held 2 s) in 1.3 N of noise at each rate,
    two seeds, no options: 8 and 32 N are found, each transition on its
    ramp, and nothing else; 3 N, below the level threshold at 10–100 Hz,
    is found (overlapping its press, nothing else) or not at all at 10 and
    15 Hz, found by the rest test at 20–100 Hz, and found on its ramps at
    250 Hz and more, where the threshold is ≤ 2.4 N."""
    demo, truth = _board_demo(seed, float(rate), presses=(press,),
                              hold=(2.0, 2.0))
    signals = detection_signals(demo)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        found = detect_contacts(demo, signals=signals)
    errors = _on_ramps(found, truth, signals)
    if press > 5.0 or rate >= 20:
        assert list(errors) == [0], found


@pytest.mark.parametrize("rate", [100, 250])
def test_board_logs_have_no_false_contact(rate):
    """Four more seeds of the whole board log at 100 and 250 Hz: every
    press of 6 N and more found on its ramps, no other contact (a 3 N
    press, found or not, does not turn its fall or the offset's drift with
    the posture into a contact)."""
    for seed in (2, 3, 4, 5):
        demo, truth = _board_demo(seed, float(rate))
        signals = detection_signals(demo)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            found = detect_contacts(demo, signals=signals)
        errors = _on_ramps(found, truth, signals)
        assert {p for p, force in enumerate(truth["presses"])
                if force > 5.0} <= set(errors), (seed, errors)


@pytest.mark.parametrize("wait", [(0.4, 0.8), (0.0, 0.1)])
def test_board_presses_without_settling(wait):
    """Board logs at 20 Hz whose presses start as the arm's move ends (no
    settling) and, in the second case, whose moves start as the press
    ends, ten seeds: every press of 6 N and more found, no false contact —
    a steep press whose departure is seen early in its rise is not ended
    there (the level starts below a fraction of the contact's median
    level; before that fix seed 34 had its 32 N press cut into two and a
    false contact after it). (Timing as in the logs with settling:
    benchmarks/detection.py.)"""
    for seed in range(30, 40):
        demo, truth = _board_demo(seed, 20.0, settle=(0.0, 0.1), wait=wait)
        signals = detection_signals(demo)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            found = detect_contacts(demo, signals=signals)
        errors = _on_ramps(found, truth, signals, timed=False)
        assert {p for p, force in enumerate(truth["presses"])
                if force > 5.0} <= set(errors), (seed, errors)


# -- the rest test ------------------------------------------------------------

def _standing_demo(force, rate_hz=20.0, duration=30.0, noise=1.3, seed=0,
                   q=None):
    """A recording of an arm standing at the ready posture (or moving along
    ``q``, (N, 7)) with the wrench ``force(t)`` (N, 3) in white noise."""
    from kinteach_drake.record import Demonstration

    rng = np.random.default_rng(seed)
    t = np.arange(int(duration * rate_hz)) / rate_hz
    if q is None:
        q = np.tile(robot.FR3_READY_Q, (t.size, 1))
    wrench = np.zeros((t.size, 6))
    wrench[:, :3] = force(t) + rng.normal(0.0, noise, (t.size, 3))
    return Demonstration.from_arrays(t, q, wrench=wrench)


def _pulse(t, start, stop, force, ramp=0.15):
    """A press of ``force`` (3-vector, N) with minimum-jerk ramps."""
    up = real_like._min_jerk((t - start) / ramp)
    down = real_like._min_jerk((t - (stop - ramp)) / ramp)
    return (up - down)[:, None] * np.asarray(force)


@pytest.mark.parametrize("seed", range(5))
def test_rest_test_finds_no_press_in_noise_alone(seed):
    """An arm standing for 2 minutes at 20 Hz in 1.3 N of white noise: the
    rest test runs (the level threshold follows the noise) and finds
    nothing — its threshold, 5.5 σ of the scan's difference of means,
    leaves white noise below 1e-3 false presses per stretch of ≤ 120
    blocks."""
    demo = _standing_demo(lambda t: np.zeros((t.size, 3)), duration=120.0,
                          seed=seed)
    signals = detection_signals(demo)
    assert signals.rest_sigmas == 5.5 and signals.level_threshold > 3.0
    assert detect_contacts(demo, signals=signals) == ()


def test_rest_test_finds_two_weak_presses_at_one_posture():
    """Two 3 N presses (below the level threshold, ≈ 4 N) while the arm
    stands: both found (the scan is repeated either side of the first
    press it takes), nothing else."""
    presses = [(5.0, 7.0), (12.0, 13.5)]
    push = np.array([0.0, 0.0, 3.0])
    demo = _standing_demo(lambda t: sum(_pulse(t, a, b, push)
                                        for a, b in presses))
    signals = detection_signals(demo)
    assert signals.level_threshold > 3.0
    found = detect_contacts(demo, signals=signals)
    truth = {"touchdowns": [a for a, _ in presses],
             "liftoffs": [b for _, b in presses], "presses": [3.0, 3.0],
             "rises": [0.15, 0.15], "falls": [0.15, 0.15]}
    assert sorted(_on_ramps(found, truth, signals)) == [0, 1]


def test_rest_test_splits_a_double_press_at_one_posture():
    """Two 3 N presses 1 s long with a release of 0.5 s between them, the
    arm standing 1 s before and after them, five seeds: two contacts, each
    on its own press — the interval over both presses differs from the
    free level about as much as one press does, and when it is the one
    taken, the release inside it splits it."""
    for seed in range(5):
        presses = [(5.0, 6.0), (6.5, 7.5)]
        t_move = np.arange(int(12.0 * 20)) / 20.0
        move = real_like._min_jerk((t_move - 8.5) / 2.0) \
            - real_like._min_jerk((4.0 - t_move) / 2.0)
        q = robot.FR3_READY_Q + move[:, None] * np.full(7, 0.3)
        demo = _standing_demo(lambda t: sum(
            _pulse(t, a, b, [0.0, 0.0, 3.0], ramp=0.1) for a, b in presses),
            duration=12.0, seed=seed, q=q)
        found = detect_contacts(demo)
        truth = {"touchdowns": [a for a, _ in presses],
                 "liftoffs": [b for _, b in presses],
                 "presses": [3.0, 3.0], "rises": [0.1, 0.1],
                 "falls": [0.1, 0.1]}
        assert sorted(_on_ramps(found, truth, detection_signals(demo))) \
            == [0, 1], (seed, found)


def test_rest_press_timing():
    """A 3 N press held 1.5 s at rest (straight ramps of 0.15 s, which the
    ramp fit models exactly) in 1.3 N of noise at 20 Hz, 20 seeds: found
    every time, and the touch-down and lift-off errors against the true
    start of the rise and end of the fall have a median within one sample
    (the issue's bar; single ones reach several samples, as the noise's
    excursions over a few samples are as large as the press)."""
    errors = []
    for seed in range(20):
        ramp = lambda x: np.clip(x, 0.0, 1.0)  # noqa: E731
        demo = _standing_demo(lambda t: (ramp((t - 5.0) / 0.15) - ramp(
            (t - 6.35) / 0.15))[:, None] * np.array([0.0, 0.0, 3.0]),
            duration=12.0, seed=seed)
        found = detect_contacts(demo)
        assert len(found) == 2, (seed, found)
        errors += [found[0].time - 5.0, found[1].time - 6.5]
    errors = np.abs(errors)
    assert np.median(errors) <= 0.05, np.round(errors, 3)


def test_rest_test_needs_the_free_level_back():
    """A 3 N step while the arm stands that stays until the arm moves away
    (a load taken, not a press): the level after the step does not stand
    out from the rest of the standing stretch after it, so the rest test
    finds no press; and an explicit force threshold turns the rest test
    off."""
    t = np.arange(int(20.0 * 20)) / 20.0
    move = real_like._min_jerk((t - 14.0) / 2.0)
    q = robot.FR3_READY_Q + move[:, None] * np.full(7, 0.3)
    demo = _standing_demo(
        lambda t: (t >= 8.0)[:, None] * np.array([0.0, 0.0, 3.0]),
        duration=20.0, q=q)
    assert detect_contacts(demo) == ()
    press = _standing_demo(lambda t: _pulse(t, 5.0, 7.0, [0.0, 0.0, 3.0]))
    assert len(detect_contacts(press)) == 2
    assert detection_signals(press, force_threshold=6.0).rest_sigmas is None
    assert detect_contacts(press, force_threshold=6.0) == ()


@pytest.mark.xfail(strict=True, reason=(
    "not met: within one sample is below what the noise allows for the "
    "board's smooth presses — the Cramér–Rao bound of the onset of an 8 N "
    "minimum-jerk press in 1.3 N noise is a standard deviation of 46–56 ms "
    "at 20 Hz, 22–35 ms at 50 Hz, 15–25 ms at 100 Hz, 10–16 ms at 250 Hz, "
    "5–8 ms at 1 kHz (ramps of 0.1–0.25 s), a sample at 20 Hz and more "
    "from 50 Hz on — and the shape-free ramp fit is late (touch-down) or "
    "early (lift-off) by 0.19 of a minimum-jerk ramp's duration, 19–48 ms"))
def test_every_transition_within_one_sample():
    """The bar as the issue states it: 8 and 32 N presses, seeds 0 and 1,
    10 Hz to 1 kHz, every transition within max(one sample, 5 ms)."""
    worst = []
    for rate in (10, 15, 20, 50, 100, 250, 1000):
        for seed in (0, 1):
            for press in (8.0, 32.0):
                demo, truth = _board_demo(seed, float(rate),
                                          presses=(press,), hold=(2.0, 2.0))
                signals = detection_signals(demo)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    found = detect_contacts(demo, signals=signals)
                step = float(np.median(np.diff(demo.t)))
                errors = _on_ramps(found, truth, signals)[0]
                worst.append(max(abs(e) * step for e in errors)
                             / max(step, 0.005))
    assert max(worst) <= 1.0, np.round(worst, 2)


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
        assert len(inspected) == 10  # the five presses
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


@pytest.mark.parametrize("rate", [10, 15, 20, 50, 100, 250, 1000])
def test_board_log_at_every_rate(rate, tmp_path, run_kinteach_in_process):
    """One 8 N press in 1.3 N noise at each rate through the command line
    with no flags: inspect finds it (no other transition), each transition
    on its ramp (see _on_ramps); optimize runs."""
    columns, truth = real_like.board_log(0, rate_hz=rate, presses=(8.0,),
                                         hold=(2.0, 2.0))
    path = real_like.write_csv(tmp_path / f"board{rate}.csv", columns)
    code, out, err = run_kinteach_in_process("inspect", path)
    assert code == 0, err
    found = _transitions(out)
    assert [k for k, _ in found] == ["touchdown", "liftoff"], out
    # The same transitions as the library's, on the press's ramps.
    signals = detection_signals(_quiet_load(path))
    library = detect_contacts(_quiet_load(path), signals=signals)
    assert [(c.kind, round(c.time, 4)) for c in library] == found
    _on_ramps(library, truth, signals)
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
    assert len(holds) == 5  # the five presses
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
        truth["board"]["liftoffs"][1]  # the 3 N press, the softest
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
