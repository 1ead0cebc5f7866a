"""Long run (reliability): 10 simulated minutes of continuous wiping
cycles; checks that nothing drifts, grows or leaks, and writes the result
to RESULTS.md. The experiment itself, its criteria and their bounds are in
``kinteach_drake.experiments.long_run``."""

import argparse
import sys

from results import machine, update_section  # noqa: I100 (local module)

from kinteach_drake.experiments import long_run


def _progress(chunk):
    print(f"  t = {chunk['t']:.0f} s, wall {chunk['wall_s']:.0f} s, RSS "
          f"{chunk['rss_mib']:.1f} MiB, {chunk['cycles_started']} cycles "
          f"started", file=sys.stderr, flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0,
                        help="simulated time, s")
    parser.add_argument("--chunk", type=float, default=10.0,
                        help="simulated time per AdvanceTo (and log drain), s")
    parser.add_argument("--warmup-chunks", type=int, default=3,
                        help="chunks before the memory reference")
    parser.add_argument("--null-space-stiffness", type=float, nargs="+",
                        default=[], metavar="K",
                        help="after the teaching configuration, also run "
                        "with these null-space stiffnesses (N·m/rad; a "
                        "diagnosis)")
    parser.add_argument("--json", help="also write the runs to this file")
    parser.add_argument("--no-write", action="store_true",
                        help="do not update RESULTS.md")
    args = parser.parse_args(argv)
    if args.warmup_chunks < 0:
        raise SystemExit("--warmup-chunks: must be ≥ 0")
    lines = [
        "## Long run (reliability, item 4)", "",
        f"Measured {machine()}; `benchmarks/long_run.py --duration "
        f"{args.duration:g} --chunk {args.chunk:g}`. Continuous wiping "
        "cycles of the default simulated participant on the pipe (the "
        "study's set-up), controller in the teaching configuration "
        "(state-dependent damping, h5, p_ths 0.15 m, v_ths −0.002 m/s, "
        "torque rate 1000 N·m/s). The diagram's loggers are drained after "
        "every chunk (per-cycle numbers kept, samples dropped). Criteria "
        "and their physical bounds: see the docstring of "
        "`kinteach_drake/experiments/long_run.py`; statistics over the "
        "cycle starts from cycle 1 on (cycle 0 starts at rest).", ""]
    runs = []
    defaults = long_run.Setup().params("state_dependent")
    for stiffness in [None] + args.null_space_stiffness:
        label = ("teaching configuration (null-space stiffness "
                 f"{defaults.null_space_stiffness:g} N·m/rad, damping "
                 f"{defaults.null_space_damping:g} N·m·s/rad)"
                 if stiffness is None else
                 f"null-space stiffness {stiffness:g} N·m/rad (diagnosis)")
        print(f"long run: {args.duration:g} s, {label}", file=sys.stderr,
              flush=True)
        run = long_run.simulate_long_run(args.duration, chunk_s=args.chunk,
                                         null_space_stiffness=stiffness,
                                         progress=_progress)
        checks = long_run.evaluate(run, warmup_chunks=args.warmup_chunks)
        runs.append({"label": label, "run": run, "checks": checks})
        for c in checks:
            print(f"  {'PASS' if c['passed'] else 'FAIL'} {c['name']}: "
                  f"{long_run.format_value(c['value'], c['unit'])} (bound "
                  f"{long_run.format_value(c['bound'], c['unit'])}); "
                  f"{c['detail']}")
        lines += long_run.run_markdown(run, checks,
                                       label[0].upper() + label[1:]) \
            + [""]
    text = "\n".join(lines)
    print(text)
    if args.json:
        import pathlib

        from kinteach_drake.fileio import ensure_output_dir, write_json
        ensure_output_dir(pathlib.Path(args.json).parent, argument="--json")
        write_json(args.json, runs)
    if not args.no_write:
        update_section("long_run", text)
        print("wrote benchmarks/RESULTS.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
