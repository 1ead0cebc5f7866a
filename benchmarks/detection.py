"""Benchmark of contact detection on logs with real statistics (issue 15):
the task-board log of tests/real_like.py (presses of 8, 3, 15, 32, 6 N with
a human's minimum-jerk ramps of 0.1–0.25 s, 1.3 N white noise per force
component, an offset that follows the posture, ±2 ms jitter below 100 Hz)
at 10 Hz to 1 kHz, 40 seeds each (and at 20 and 50 Hz with presses that
start as the arm's move ends), and the 1 kHz FR3 free-motion logs (10
seeds), through ``detect_contacts`` with no options.

Against the generator's truth (the start of each force rise, the end of
each fall): which presses are found (a detected contact overlapping
exactly one press), false contacts (overlapping none, or a press found
twice), and the timing error of each found press's transitions. The
issue's bar is "the button presses in the 20 Hz log are found within one
sample". Writes the "detection" section of benchmarks/RESULTS.md.

    .venv/bin/python benchmarks/detection.py [--seeds 40]
"""

import argparse
import pathlib
import sys
import tempfile
import time
import warnings

import numpy as np
from results import machine, update_section  # noqa: I100 (local module)

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]
                       / "tests"))
import real_like  # noqa: E402 (the generators of the test logs)

from kinteach_drake.record import (detect_contacts,  # noqa: E402
                                   detection_signals, load_demonstration)

RATES = (10, 15, 20, 30, 50, 100, 250, 1000)
PRESSES = (8.0, 3.0, 15.0, 32.0, 6.0)


def run_rate(rate, seeds, **kwargs):
    found = {f: 0 for f in PRESSES}
    errors = {f: [] for f in PRESSES}
    false = thresholds = 0
    rest = []
    for seed in seeds:
        demo, truth = real_like.board_demo(seed, rate_hz=float(rate),
                                           **kwargs)
        signals = detection_signals(demo)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            contacts = detect_contacts(demo, signals=signals)
        step = float(np.median(np.diff(demo.t)))
        matched, wrong = real_like.match_presses(contacts, truth)
        false += wrong
        thresholds += signals.level_threshold
        rest.append(signals.rest_sigmas is not None)
        for p, pair in matched.items():
            force = truth["presses"][p]
            found[force] += 1
            errors[force] += [abs(e) / step for e in pair]
    return dict(rate=rate, found=found, errors=errors, false=false,
                threshold=thresholds / len(seeds), rest=np.mean(rest))


def free_motion(seeds):
    """Transitions found in the FR3 free-motion logs, written as a logger
    writes them and loaded as the CLI loads them."""
    counts = {"external": 0, "torque": 0}
    with tempfile.TemporaryDirectory() as folder:
        for seed in seeds:
            columns, _ = real_like.fr3_free_motion_log(seed)
            path = real_like.write_csv(pathlib.Path(folder) / f"{seed}.csv",
                                       columns, integer_time=True)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                demo = load_demonstration(path)
                for source in counts:
                    counts[source] += len(detect_contacts(demo,
                                                          source=source))
    return counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=40)
    args = parser.parse_args(argv)
    seeds = range(args.seeds)
    start = time.perf_counter()
    rows = []
    for rate in RATES:
        rows.append(run_rate(rate, seeds))
        print(f"{rate} Hz done", flush=True)
    unsettled = [(rate, wait, run_rate(rate, seeds, settle=(0.0, 0.1),
                                       wait=wait))
                 for rate in (20, 50) for wait in ((0.4, 0.8), (0.0, 0.1))]
    free = free_motion(range(10))
    wall = time.perf_counter() - start
    n = len(seeds)

    def within(values, limit):
        return f"{100 * np.mean(np.asarray(values) <= limit):.0f} %" \
            if values else "—"

    lines = [
        "## Contact detection on logs with real statistics (issue 15)", "",
        f"Measured {machine()}; `benchmarks/detection.py --seeds {n}`, "
        f"{wall:.0f} s. The task-board log of `tests/real_like.py` "
        "(presses of 8, 3, 15, 32, 6 N, minimum-jerk ramps of 0.1–0.25 s, "
        "1.3 N white noise per component, an offset that follows the "
        f"posture) at each rate, {n} seeds, `detect_contacts` with no "
        "options. Found: a detected contact overlapping exactly one press; "
        "false: one overlapping none (or a press found twice). Errors: "
        "|detected − true| of each found press's touch-down (start of the "
        "rise) and lift-off (end of the fall), in samples.", "",
        "| rate | θ (N) | rest test | found 3 / 6 / 8 / 15 / 32 N | false "
        "| within 1 sample, 6–32 N | within 1 sample, 3 N | median error "
        "6–32 N / 3 N (ms) |",
        "|---:|---:|---:|---|---:|---:|---:|---|",
    ]
    bar = None
    for row in rows:
        strong = [e for f in (6.0, 8.0, 15.0, 32.0)
                  for e in row["errors"][f]]
        weak = row["errors"][3.0]
        ms = 1e3 / row["rate"]
        median = (f"{ms * np.median(strong):.0f} / "
                  + (f"{ms * np.median(weak):.0f}" if weak else "—"))
        lines.append(
            f"| {row['rate']} Hz | {row['threshold']:.2f} | "
            f"{100 * row['rest']:.0f} % | "
            + " / ".join(str(row["found"][f])
                         for f in (3.0, 6.0, 8.0, 15.0, 32.0))
            + f" of {n} | {row['false']} | {within(strong, 1)} | "
            f"{within(weak, 1)} | {median} |")
        if row["rate"] == 20:
            every = strong + weak
            bar = (sum(row["found"].values()) == len(PRESSES) * n
                   and row["false"] == 0 and max(every) <= 1.0)
            found20 = sum(row["found"].values())
            share20 = np.mean(np.asarray(every) <= 1.0)
    lines += [
        "", "Presses that start as the move ends (the arm stands 0–0.1 s "
        "before them; after them 0.4–0.8 s or 0–0.1 s), the same seeds:",
        "", "| rate | stands after | found 3 / 6 / 8 / 15 / 32 N | false |",
        "|---:|---|---|---:|",
        *[f"| {rate} Hz | {wait[0]:g}–{wait[1]:g} s | "
          + " / ".join(str(row["found"][f])
                       for f in (3.0, 6.0, 8.0, 15.0, 32.0))
          + f" of {n} | {row['false']} |" for rate, wait, row in unsettled],
    ]
    lines += [
        "",
        f"FR3 free-motion logs (1 kHz, 0.45–4 ms steps, 9–14 % repeated "
        f"rows), 10 seeds: {free['external']} transitions from τ_ext, "
        f"{free['torque']} from τ_J and our model.", "",
        f"Bar (20 Hz: every press found, each transition within one "
        f"sample): **{'met' if bar else 'NOT met'}** — {found20} of "
        f"{len(PRESSES) * n} presses found, {100 * share20:.0f} % of their "
        "transitions within one sample (the README's account of the "
        "Cramér–Rao bound of a smooth press's onset).",
    ]
    text = "\n".join(lines)
    print(text)
    update_section("detection", text)
    print("wrote benchmarks/RESULTS.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
