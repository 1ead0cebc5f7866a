"""``kinteach inspect RECORDING``: what a recording holds and where its
contact transitions are (paper §V-A, Fig. 6(a)/(b))."""

from __future__ import annotations

import pathlib

from kinteach_drake.commands.recording_options import (
    add_detection_arguments, add_recording_arguments)


def configure_parser(parser):
    add_recording_arguments(parser)
    parser.add_argument("--plot", metavar="FILE.png",
                        help="write the plot of joint positions, the force "
                             "(or external torque) level and its rate with "
                             "the thresholds and the contact lines")
    add_detection_arguments(parser)


def _vector(v):
    return "[" + ", ".join(f"{x:+.3f}" for x in v) + "]"


def _contact_lines(contacts):
    lines = []
    for c in contacts:
        normal = "normal unknown" if c.normal is None else \
            f"normal {_vector(c.normal)}"
        lines.append(f"  {c.kind:<9}  t = {c.time:9.4f} s  (sample "
                     f"{c.index})  {normal}")
    return lines or ["  (none)"]


def summary(demo, path, detected, signals) -> str:
    """The text ``kinteach inspect`` prints."""
    import numpy as np

    steps = np.diff(demo.t)
    lines = [
        f"recording: {path}",
        f"  samples   {demo.num_samples}",
        f"  duration  {demo.duration:.4f} s  (t = {demo.t[0]:.4f} .. "
        f"{demo.t[-1]:.4f} s)",
        f"  rate      {demo.rate_hz:.2f} Hz  (time step "
        f"{steps.min() * 1e3:.3f} .. {steps.max() * 1e3:.3f} ms)",
        f"  channels  {', '.join(demo.channels)}",
    ]
    ignored = demo.meta.get("ignored_columns")
    if ignored:
        lines.append(f"  ignored   {len(ignored)} columns: "
                     f"{', '.join(map(str, ignored))}")
    topics = demo.meta.get("topics")
    if isinstance(topics, dict):
        lines.append("  topics    " + ", ".join(
            f"{k} {v}" for k, v in topics.items() if v))
    lines += [f"annotated contacts: {len(demo.contacts)}",
              *_contact_lines(demo.contacts)]
    if signals is None:
        lines.append("detected contacts: not detected (the recording has no "
                     "wrench or joint torques; annotate contacts by hand)")
    else:
        o = signals.options
        what = {"wrench": "wrench",
                "external": "robot's external-torque estimate (tau_ext)",
                "torque": "external torque estimated from tau and our "
                          "model"}[signals.source]
        unit = signals.unit
        timing = ("least-squares ramps (the level noise hides a quarter of "
                  "the threshold)" if signals.timing == "ramp" else
                  f"rate peaks > {signals.rate_threshold:.4g} {unit}/s, "
                  f"else where the level leaves a band of "
                  f"{signals.band:.3g} {unit}")
        rest = "" if signals.rest_sigmas is None else (
            f", or while the arm stands a press's mean force departs by "
            f">= {signals.rest_sigmas:g} σ of its mean's difference")
        lines.append(
            f"detected contacts: {len(detected)}  (from the {what}: the "
            f"level departs from the free-motion level by > "
            f"{signals.level_threshold:.4g} {unit}, back within "
            f"{0.5 * signals.level_threshold:.4g} {unit}{rest}; timed by "
            f"{timing})")
        lines.append(
            f"  settings  cutoff {o.cutoff_hz:.4g} Hz, timing cutoff "
            f"{o.timing_cutoff_hz:.4g} Hz, separation "
            f"{o.min_separation * 1e3:.4g} ms, level window "
            f"{o.level_window * 1e3:.4g} ms; noise σ "
            f"{float(np.max(signals.noise)):.3g} {unit} (of the level "
            f"{float(np.max(signals.level_noise)):.3g} {unit}), rate noise "
            f"{signals.rate_noise:.3g} {unit}/s, peak rate "
            f"{signals.rate.max():.4g} {unit}/s")
        lines += _contact_lines(detected)
    return "\n".join(lines)


def free_level_distance(signals, detected):
    """‖level − free-motion level‖ at each sample (N or N·m): the level the
    pairing compares with its threshold; the free-motion level is that of
    the first level window, then the one after each lift-off."""
    import numpy as np

    rate_hz = 1.0 / float(np.median(np.diff(signals.t)))
    window = max(1, int(round(signals.options.level_window * rate_hz)))
    level = signals.level
    reference = np.empty_like(level)
    free = level[:window].mean(axis=0)
    start = 0
    for c in detected:
        if c.kind == "liftoff":
            reference[start:c.index] = free
            free = level[c.index:c.index + window].mean(axis=0)
            start = c.index
    reference[start:] = free
    return np.linalg.norm(level - reference, axis=1)


def plot(demo, detected, signals, filename):
    """Fig. 6(a)/(b)-style figure: (a) joint positions, (b) the force (or
    external torque) level against the free-motion level with its
    threshold, (c) its rate with the rate threshold, all with the contact
    lines; written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake.fileio import save_figure

    rows = 3 if signals is not None else 1
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8, 2.4 * rows),
                             squeeze=False)
    axes = axes[:, 0]
    for j in range(demo.q.shape[1]):
        axes[0].plot(demo.t, demo.q[:, j], lw=1, label=f"q{j + 1}")
    axes[0].set_ylabel("joint position (rad)")
    axes[0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    axes[0].set_title("(a) joint positions")
    if signals is not None:
        symbol = "f" if signals.source == "wrench" else "τ"
        axes[1].plot(signals.t, free_level_distance(signals, detected),
                     lw=1, color="k")
        axes[1].axhline(signals.level_threshold, color="0.5", ls=":",
                        label="threshold")
        axes[1].axhline(0.5 * signals.level_threshold, color="0.7",
                        ls=":", label="exit (half the threshold)")
        axes[1].set_ylabel(f"‖{symbol} − {symbol}_free‖ ({signals.unit})")
        axes[1].set_title(f"(b) level of the filtered {signals.source} "
                          "against the free-motion level")
        axes[2].plot(signals.t, signals.rate, lw=1, color="k")
        axes[2].axhline(signals.rate_threshold, color="0.5", ls=":",
                        label="threshold")
        axes[2].set_ylabel(f"‖d{symbol}/dt‖ ({signals.unit}/s)")
        axes[2].set_title(f"(c) rate of the filtered {signals.source}")
    colors = {"touchdown": "tab:green", "liftoff": "tab:red"}
    for contacts, style, label in ((detected, "-", "detected"),
                                   (demo.contacts, "--", "annotated")):
        for c in contacts:
            for ax in axes:
                ax.axvline(c.time, color=colors[c.kind], ls=style, lw=1,
                           label=f"{label} {c.kind}")
    handles, labels = axes[-1].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    if len(axes) > 1:
        axes[-1].legend(unique.values(), unique.keys(), fontsize=7,
                        loc="center left", bbox_to_anchor=(1.0, 0.5))
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    save_figure(fig, filename)


def run(args):
    from kinteach_drake.cli import reported_warnings
    from kinteach_drake.commands.recording_options import (
        detect, detection_options, load_recording)

    if args.plot:  # before any output: the summary alone is not the result
        folder = pathlib.Path(args.plot).parent
        if not folder.is_dir():
            raise ValueError(f"--plot: folder {folder} does not exist; "
                             "create it or choose another path")
    options = detection_options(args)
    with reported_warnings():
        demo = load_recording(args)
        signals, detected = detect(demo, options)
    print(summary(demo, args.recording, detected, signals))
    if args.plot:
        plot(demo, detected, signals, args.plot)
        print(f"plot: {args.plot}")
    return 0
