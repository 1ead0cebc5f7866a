"""Generators of test logs with the statistics of real robot recordings
(the lab's real logs are held back as acceptance cases; these stand in for
them):

* :func:`board_log` — a task-board session of an arm with an estimated
  end-effector wrench (libfranka's O_F_ext_hat_K, base frame) at 20 Hz by
  default: moves between buttons, presses of 3–32 N (one of 8 N) with a
  human's ramps and hold, 1.3 N white noise per force component, an offset
  that depends on the posture, ±2 ms time-stamp jitter;
* :func:`fr3_free_motion_log` — an FR3 libfranka log at about 1 kHz with ns
  stamps, q, dq, τ_J and tau_ext_hat_filtered in free motion: logger time
  steps of 0.45–4 ms, 9–14 % of rows repeating the previous robot state
  (sample-and-hold), dq noise such that τ_J − ID(q, dq, np.gradient(dq))
  spans 31–82 N·m peak to peak on joints 1–4, and the robot's own τ_ext
  (joint friction and model error) spanning 3–4.5 N·m;
* :func:`demonstration_15hz` — a kinesthetic demonstration at 15 Hz with q
  only.

Each returns the columns (libfranka names) and the truth; :func:`write_csv`
writes them as a logger would.
"""

from __future__ import annotations

import numpy as np

from kinteach_drake import robot

Q0 = robot.FR3_READY_Q


def _min_jerk(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


def _posture(rng, scale=0.35):
    return Q0 + rng.uniform(-scale, scale, 7) * np.array(
        [1, 0.6, 1, 0.6, 1, 0.6, 1])


def write_csv(path, columns: dict, *, integer_time=False):
    """Writes ``columns`` ({name: (N,) array}) with a header row, time first,
    every number in full precision (ns stamps as integers)."""
    names = list(columns)
    data = [columns[n] for n in names]
    with open(path, "w") as handle:
        handle.write(",".join(names) + "\n")
        for k in range(len(data[0])):
            cells = [str(int(data[0][k])) if integer_time else
                     repr(float(data[0][k]))]
            cells += [repr(float(c[k])) for c in data[1:]]
            handle.write(",".join(cells) + "\n")
    return path


def board_log(seed=0, *, rate_hz=20.0, presses=(8.0, 3.0, 15.0, 32.0, 6.0),
              noise=1.3, hold=(0.8, 3.85), jitter=0.002, settle=(0.3, 0.6),
              wait=(0.4, 0.8)):
    """A task-board session (see the module docstring). Before each press
    the arm stands for ``settle`` s and after it for ``wait`` s (uniform
    in the ranges; (0, 0.1): the press starts as the move ends).

    Returns (columns, truth): columns ``time`` (s), ``q_0..q_6``,
    ``O_F_ext_hat_K_0..5``; truth {"touchdowns", "liftoffs": times s (the
    start of each force rise, the end of each fall), "presses": N,
    "holds": (start, end) s of each stationary press, "rises", "falls":
    the durations of each press's minimum-jerk ramps, s}.
    """
    rng = np.random.default_rng(seed)
    # Segments: move (1.5–2.5 s), settle, press (ramp up 0.1–0.25 s,
    # hold, ramp down 0.1–0.2 s), wait.
    plan, t = [], 1.0
    postures = [_posture(rng) for _ in range(len(presses) + 1)]
    for i, force in enumerate(presses):
        move = rng.uniform(1.5, 2.5)
        settle_s = rng.uniform(*settle)
        rise, fall = rng.uniform(0.1, 0.25), rng.uniform(0.1, 0.2)
        duration = hold[0] if i else hold[1]
        if i > 1:
            duration = rng.uniform(*hold)
        start = t + move + settle_s
        plan.append(dict(move=(t, t + move), a=postures[i],
                         b=postures[i + 1], press=(start, rise, duration,
                                                   fall), force=force))
        t = start + rise + duration + fall + rng.uniform(*wait)
    end = t + 1.0
    n = int(end * rate_hz)
    times = np.arange(n) / rate_hz + rng.uniform(-jitter, jitter, n) * (
        rate_hz <= 100)
    times[0] = 0.0
    times = np.maximum.accumulate(times + np.arange(n) * 1e-9)
    q = np.tile(postures[0], (n, 1))
    profile = np.zeros(n)
    truth = {"touchdowns": [], "liftoffs": [], "presses": list(presses),
             "holds": [], "rises": [], "falls": []}
    for seg in plan:
        (t0, t1), a, b = seg["move"], seg["a"], seg["b"]
        phase = _min_jerk((times - t0) / (t1 - t0))
        moving = times >= t0
        q[moving] = a + phase[moving, None] * (b - a)
        start, rise, duration, fall = seg["press"]
        up = np.clip((times - start) / rise, 0, 1)
        down = np.clip((times - (start + rise + duration)) / fall, 0, 1)
        # The operator's push varies by ±10 % at 0.7 Hz while holding.
        wobble = 1 + 0.1 * np.sin(2 * np.pi * 0.7 * (times - start))
        profile += seg["force"] * (_min_jerk(up) - _min_jerk(down)) * wobble
        truth["touchdowns"].append(start)
        truth["liftoffs"].append(start + rise + duration + fall)
        truth["holds"].append((start, start + rise + duration + fall))
        truth["rises"].append(rise)
        truth["falls"].append(fall)
    # Pressing a button: the force on the tool points up (+z), mostly.
    direction = np.array([0.08, -0.05, 1.0])
    direction /= np.linalg.norm(direction)
    wrench = np.zeros((n, 6))
    wrench[:, :3] = profile[:, None] * direction
    wrench[:, 3:] = profile[:, None] * np.array([0.02, 0.03, 0.0])
    # The estimate's offset follows the posture (model error), ≈ 1–3 N.
    wrench[:, :3] += 2.0 * np.sin(q[:, [0, 1, 3]] + np.array([0.3, 1.1, 2.0]))
    wrench[:, :3] += rng.normal(0.0, noise, (n, 3))
    wrench[:, 3:] += rng.normal(0.0, 0.2, (n, 3))
    q += rng.normal(0.0, 2e-5, q.shape)  # encoder noise
    columns = {"time": times}
    columns.update({f"q_{j}": q[:, j] for j in range(7)})
    columns.update({f"O_F_ext_hat_K_{j}": wrench[:, j] for j in range(6)})
    return columns, truth


def board_demo(seed=0, **kwargs):
    """:func:`board_log` (same arguments) as a Demonstration (q and the
    wrench), with its truth."""
    from kinteach_drake.record import Demonstration

    columns, truth = board_log(seed, **kwargs)
    q = np.column_stack([columns[f"q_{j}"] for j in range(7)])
    wrench = np.column_stack([columns[f"O_F_ext_hat_K_{j}"]
                              for j in range(6)])
    return Demonstration.from_arrays(columns["time"], q, wrench=wrench), \
        truth


def match_presses(found, truth):
    """The detected contacts ``found`` (transitions) matched to the board
    log's presses: ({press index: (touch-down error, lift-off error), s —
    detected minus true start of the rise, end of the fall}, the number of
    false contacts: overlapping no press or one already matched, and an
    unpaired transition)."""
    matched, false = {}, len(found) % 2
    for down, up in zip(found[::2], found[1::2]):
        hits = [p for p, (a, b) in enumerate(zip(truth["touchdowns"],
                                                 truth["liftoffs"]))
                if down.time < b and up.time > a]
        if len(hits) != 1 or hits[0] in matched:
            false += 1
            continue
        p = hits[0]
        matched[p] = (down.time - truth["touchdowns"][p],
                      up.time - truth["liftoffs"][p])
    return matched, false


# dq noise (rad/s) per joint, chosen so that the unfiltered inverse-dynamics
# residual spans 31–82 N·m peak to peak on joints 1–4 (checked in
# test_real_like_logs).
DQ_NOISE = np.array([0.007, 0.003, 0.005, 0.005, 0.006, 0.006, 0.006])
# Peak-to-peak span of the robot's own τ_ext per joint, N·m (joints 1–4:
# 3–4.5 N·m).
TAU_EXT_SPAN = np.array([3.2, 4.4, 3.0, 3.8, 1.2, 1.0, 0.6])


def fr3_free_motion_log(seed=0, *, duration=8.0, repeat_fraction=0.115):
    """An FR3 libfranka log in free motion (see the module docstring).

    Returns (columns, truth): columns ``time`` (int ns), ``q_0..6``,
    ``dq_0..6``, ``tau_J_0..6``, ``tau_ext_hat_filtered_0..6`` and two
    columns a logger also writes (``control_command_success_rate``,
    ``q_d_0``); truth {"repeat_fraction", "steps_ms": (min, max),
    "tau_ext": the true external torque (N, 7)}.
    """
    rng = np.random.default_rng(seed)
    # Logger time steps: ≈ 1 ms with a little jitter, some late samples
    # (2–4 ms) and the catch-up after them (down to 0.45 ms).
    n = int(duration * 1000)
    steps = rng.normal(1.0, 0.03, n - 1)
    late = rng.random(n - 1) < 0.01
    steps[late] = rng.uniform(2.0, 4.0, late.sum())
    early = np.flatnonzero(late)[:-1] + 1
    steps[early] = rng.uniform(0.45, 0.6, early.size)
    steps[rng.integers(0, n - 1)] = 4.0
    steps[rng.integers(0, n - 1)] = 0.45
    steps = np.clip(steps, 0.45, 4.0)
    t = np.concatenate([[0.0], np.cumsum(steps)]) * 1e-3
    # The motion: smooth multi-sine sweeps with reversals of every joint.
    amplitude = np.array([0.45, 0.3, 0.4, 0.3, 0.5, 0.35, 0.6])
    freq = rng.uniform(0.12, 0.3, 7)
    phase = rng.uniform(0, 2 * np.pi, 7)
    w = 2 * np.pi * freq
    envelope = _min_jerk(t / 1.0)[:, None] * _min_jerk(
        (t[-1] - t) / 1.0)[:, None]
    base = amplitude * (np.sin(w * t[:, None] + phase) - np.sin(phase))
    q = Q0 + envelope * base
    # Derivatives of the product, exact.
    d_env = np.gradient(envelope[:, 0], t)[:, None]
    dd_env = np.gradient(d_env[:, 0], t)[:, None]
    d_base = amplitude * w * np.cos(w * t[:, None] + phase)
    dd_base = -amplitude * w ** 2 * np.sin(w * t[:, None] + phase)
    v = envelope * d_base + d_env * base
    vdot = envelope * dd_base + 2 * d_env * d_base + dd_env * base
    # The robot's own external torque in free motion: joint friction
    # (smoothed Coulomb, viscous) and model error (∝ q̈), no contact.
    shape = np.tanh(v / 0.05) + 0.5 * v / np.abs(v).max(axis=0) + \
        0.3 * vdot / np.abs(vdot).max(axis=0)
    span = shape.max(axis=0) - shape.min(axis=0)
    tau_ext = shape * TAU_EXT_SPAN / span
    tau_ext -= tau_ext.mean(axis=0)
    tau_J = robot.inverse_dynamics(q, v, vdot) + tau_ext + rng.normal(
        0.0, 0.05, q.shape)
    from scipy import signal
    sos = signal.butter(1, 10.0, fs=1000.0, output="sos")
    tau_ext_hat = signal.sosfilt(sos, tau_ext + rng.normal(0, 0.03, q.shape)
                                 - tau_ext[0], axis=0) + tau_ext[0]
    dq = v + rng.normal(0.0, 1.0, q.shape) * DQ_NOISE
    q_meas = q + rng.normal(0.0, 1e-5, q.shape)
    # Sample-and-hold: these rows repeat the previous robot state.
    repeat = rng.random(n) < repeat_fraction
    repeat[0] = False
    for k in np.flatnonzero(repeat):
        for array in (q_meas, dq, tau_J, tau_ext_hat):
            array[k] = array[k - 1]
    stamps = 1_712_345_678_000_000_000 + np.round(t * 1e9).astype(np.int64)
    columns = {"time": stamps}
    for name, array in (("q", q_meas), ("dq", dq), ("tau_J", tau_J),
                        ("tau_ext_hat_filtered", tau_ext_hat)):
        columns.update({f"{name}_{j}": array[:, j] for j in range(7)})
    columns["control_command_success_rate"] = np.ones(n)
    columns["q_d_0"] = q[:, 0]
    return columns, {"repeat_fraction": float(repeat.mean()),
                     "steps_ms": (float(steps.min()), float(steps.max())),
                     "tau_ext": tau_ext, "t": t}


def demonstration_15hz(seed=0, *, rate_hz=15.0, duration=20.0):
    """A kinesthetic demonstration with q only at 15 Hz: four strokes
    between postures with pauses. Returns columns ``t``, ``q1..q7``."""
    rng = np.random.default_rng(seed)
    n = int(duration * rate_hz)
    t = np.arange(n) / rate_hz
    postures = [Q0] + [_posture(rng, 0.3) for _ in range(4)]
    q = np.tile(Q0, (n, 1))
    starts = np.linspace(1.0, duration - 4.0, 4)
    for i, start in enumerate(starts):
        phase = _min_jerk((t - start) / 3.0)
        moving = t >= start
        q[moving] = postures[i] + phase[moving, None] * (
            postures[i + 1] - postures[i])
    q += rng.normal(0.0, 2e-5, q.shape)
    columns = {"t": t}
    columns.update({f"q{j + 1}": q[:, j] for j in range(7)})
    return columns
