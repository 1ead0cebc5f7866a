"""``kinteach inspect RECORDING``: what a recording holds and where its
contact transitions are (paper §V-A, Fig. 6(a)/(b))."""

from __future__ import annotations

import pathlib

from kinteach_drake.record import ContactDetectionOptions

_DEFAULTS = ContactDetectionOptions()


def configure_parser(parser):
    parser.add_argument("recording",
                        help="recording file: .npz (ours) or .csv (ours or "
                             "libfranka / franka_ros column names)")
    parser.add_argument("--time-unit", choices=("s", "ns"), default="s",
                        help="unit of a CSV's time column")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="write the plot of joint positions and wrench "
                             "rate with the contact lines")
    parser.add_argument("--source", choices=("auto", "wrench", "torque"),
                        default=_DEFAULTS.source,
                        help="signal to detect contacts from (auto: the "
                             "wrench if recorded, else the joint torques)")
    parser.add_argument("--rate-threshold", type=float, metavar="N/s",
                        default=_DEFAULTS.rate_threshold,
                        help="wrench source: minimum peak of the force rate")
    parser.add_argument("--force-threshold", type=float, metavar="N",
                        default=_DEFAULTS.force_threshold,
                        help="wrench source: minimum force change of a "
                             "touch-down")
    parser.add_argument("--torque-rate-threshold", type=float,
                        metavar="N·m/s",
                        default=_DEFAULTS.torque_rate_threshold,
                        help="torque source: minimum peak of the external "
                             "torque rate")
    parser.add_argument("--torque-threshold", type=float, metavar="N·m",
                        default=_DEFAULTS.torque_threshold,
                        help="torque source: minimum external torque change "
                             "of a touch-down")
    parser.add_argument("--cutoff-hz", type=float, metavar="HZ",
                        default=_DEFAULTS.cutoff_hz,
                        help="low-pass cutoff before differentiation")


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
        f"annotated contacts: {len(demo.contacts)}",
        *_contact_lines(demo.contacts),
    ]
    if signals is None:
        lines.append("detected contacts: not detected (the recording has no "
                     "wrench or joint torques; annotate contacts by hand)")
    else:
        lines.append(
            f"detected contacts: {len(detected)}  (from the {signals.source}:"
            f" rate peaks > {signals.rate_threshold:g} {signals.unit}/s, "
            f"level change > {signals.level_threshold:g} {signals.unit}; "
            f"peak rate {signals.rate.max():.4g} {signals.unit}/s)")
        lines += _contact_lines(detected)
    return "\n".join(lines)


def plot(demo, detected, signals, filename):
    """Fig. 6(a)/(b)-style figure: (a) joint positions, (b) rate of the
    force (or torque) with the contact lines; written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kinteach_drake.fileio import save_figure

    rows = 2 if signals is not None else 1
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(8, 2.6 * rows),
                             squeeze=False)
    axes = axes[:, 0]
    for j in range(demo.q.shape[1]):
        axes[0].plot(demo.t, demo.q[:, j], lw=1, label=f"q{j + 1}")
    axes[0].set_ylabel("joint position (rad)")
    axes[0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    axes[0].set_title("(a) joint positions")
    if signals is not None:
        axes[1].plot(signals.t, signals.rate, lw=1, color="k")
        axes[1].axhline(signals.rate_threshold, color="0.5", ls=":",
                        label="threshold")
        axes[1].set_ylabel(f"‖d{'f' if signals.source == 'wrench' else 'τ'}"
                           f"/dt‖ ({signals.unit}/s)")
        axes[1].set_title(f"(b) rate of the filtered {signals.source}")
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
    from kinteach_drake.record import (detect_contacts, detection_signals,
                                       load_demonstration)

    if args.plot:  # before any output: the summary alone is not the result
        folder = pathlib.Path(args.plot).parent
        if not folder.is_dir():
            raise ValueError(f"--plot: folder {folder} does not exist; "
                             "create it or choose another path")
    with reported_warnings():
        demo = load_demonstration(args.recording, time_unit=args.time_unit)
        options = ContactDetectionOptions(
            source=args.source, rate_threshold=args.rate_threshold,
            force_threshold=args.force_threshold,
            torque_rate_threshold=args.torque_rate_threshold,
            torque_threshold=args.torque_threshold, cutoff_hz=args.cutoff_hz)
        signals, detected = None, ()
        if demo.wrench is not None or demo.tau is not None:
            signals = detection_signals(demo, options)
            detected = detect_contacts(demo, options=options,
                                       signals=signals)
    print(summary(demo, args.recording, detected, signals))
    if args.plot:
        plot(demo, detected, signals, args.plot)
        print(f"plot: {args.plot}")
    return 0
