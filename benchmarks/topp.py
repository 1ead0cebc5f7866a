"""Benchmark of the TOPP (issue 7, item 7): ours (LP and SOCP, Clarabel)
against toppra (seidel, interpolation scheme, its JointTorqueConstraint fed by
Drake's inverse dynamics) and Drake's own Toppra (kInterpolation), side by
side in one process on the same seeded FR3 path and the same grids.

Cases: (a) velocity + acceleration, (b) velocity + torque, (c) velocity
limits × 4 + torque (torque binds along most of the path), (d) velocity +
torque + contact approach speed (ours only), and (e) the taught path of
Experiment C (tests/data/wiping_path.npz, its 350 knots, the paper's limits
and ζ̇_max = 0.01 m/s, j = 3; ours only), with and without the refinement
between grid points. Every method's b(s) is checked the same way: each
limit at the grid points (with the path acceleration of both intervals that
meet there) and at 4 points inside every interval (b linear in s, s̈
constant), against the same rigid-body model.

    .venv/bin/python benchmarks/topp.py [--repeats 5] [--sizes 100 350 ...]

Writes the "topp" section of benchmarks/RESULTS.md. Times are the best of
``--repeats`` runs (the minimum is the least disturbed by other processes).
"""

from __future__ import annotations

import argparse
import logging
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from pydrake.multibody.optimization import (Toppra,  # noqa: E402
                                            ToppraDiscretization)
from pydrake.multibody.tree import MultibodyForces  # noqa: E402
from pydrake.trajectories import PiecewisePolynomial  # noqa: E402
from results import machine, update_section  # noqa: E402

from kinteach_drake import plan, robot
from kinteach_drake.experiments.wiping import WipingSetup  # noqa: E402
from kinteach_drake.plan import JointPath, PathContact, reconstruct_time

SIZES = (100, 350, 1000, 3000, 10000)
CONTACT_SPEED = 0.03  # m/s, case (d)
CONTACT_NEIGHBORS = 2
TAUGHT_PATH = ROOT / "tests" / "data" / "wiping_path.npz"
INSIDE = 4  # check points inside each interval
LIMITS = robot.GetFr3Limits()
CASES = {
    "a": "velocity + acceleration",
    "b": "velocity + torque",
    "c": "velocity × 4 + torque (torque-bound)",
    "d": "velocity + torque + contact (ζ̇_max = 0.03 m/s, j = 2)",
}


def seeded_path() -> JointPath:
    """The FR3 path of the tests: three sinusoids per joint around the ready
    pose (seed 1), 60 knots, contacts at knots 20 and 40."""
    rng = np.random.default_rng(1)
    ready = robot.FR3_READY_Q
    margin = np.minimum(ready - LIMITS.position_lower,
                        LIMITS.position_upper - ready)
    u = np.linspace(0.0, 1.0, 60)[:, None]
    q = np.tile(ready, (60, 1))
    for f in (0.25, 0.5, 0.75):
        amplitude = rng.uniform(-1, 1, 7) * np.minimum(0.5, 0.15 * margin)
        phase = rng.uniform(0, 2 * np.pi, 7)
        q = q + amplitude * (np.sin(2 * np.pi * f * u + phase)
                             - np.sin(phase))
    up = np.array([0.0, 0.0, 1.0])
    return JointPath.from_knots(q, contacts=[
        PathContact(index=20, s=0.0, kind="touchdown", normal=up),
        PathContact(index=40, s=0.0, kind="liftoff", normal=-up)])


def taught_path() -> JointPath:
    """The path of Experiment C's simulated wiping demonstration (350
    knots, 6 contact transitions), as the tests use it."""
    data = np.load(TAUGHT_PATH)
    return JointPath.from_knots(data["q"], contacts=[
        PathContact(index=int(i), s=0.0, kind=str(kind), normal=normal,
                    time=float(time))
        for i, kind, normal, time in zip(
            data["contact_index"], data["contact_kind"],
            data["contact_normal"], data["contact_time"])])


def case_limits(case) -> plan.TOPPLimits:
    if case == "a":
        return plan.TOPPLimits(torque=None, acceleration=LIMITS.acceleration)
    if case == "b":
        return plan.TOPPLimits()
    if case == "c":
        return plan.TOPPLimits(velocity=4 * LIMITS.velocity)
    return plan.TOPPLimits(contact_speed=CONTACT_SPEED,
                           contact_neighbors=CONTACT_NEIGHBORS)


# --------------------------------------------------------------------------
# The methods. Each returns (b on the grid, dynamics s, build s, solve s).


def run_ours(path, grid, limits, objective, plant, context,
             refinement=plan.Refinement(margin=0.0)):
    """The TOPPResult's b is on its grid (``r.s``: ``grid`` and what the
    refinement inserted). The bang-bang profile of issue 7, with its
    tolerance and no margin."""
    path_ = path if limits.contact_speed is not None else \
        path.without_contacts()
    r = plan.solve_topp(path_, limits=limits, grid=grid, objective=objective,
                        plant=plant, context=context, refinement=refinement,
                        profile="bang-bang")
    return r.b, r.dynamics_time, r.build_time, r.solve_time, r


class DrakeInverseDynamics:
    """toppra's inv_dyn(q, v, a) = M a + C v − τ_g from Drake, timed."""

    def __init__(self, plant):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.forces = MultibodyForces(plant)
        self.seconds = 0.0

    def __call__(self, q, v, a):
        tic = time.perf_counter()
        plant, context = self.plant, self.context
        plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
        tau = plant.CalcInverseDynamics(context, a, self.forces) \
            - plant.CalcGravityGeneralizedForces(context)
        self.seconds += time.perf_counter() - tic
        return tau


def run_toppra(path, grid, limits, plant):
    import toppra
    import toppra.algorithm
    import toppra.constraint as tc
    inv_dyn = DrakeInverseDynamics(plant)
    tic = time.perf_counter()
    geometric = toppra.SplineInterpolator(path.s, path.q)  # same spline
    constraints = [tc.JointVelocityConstraint(
        np.stack([-limits.velocity, limits.velocity], axis=1))]
    if limits.acceleration is not None:
        constraints.append(tc.JointAccelerationConstraint(
            np.stack([-limits.acceleration, limits.acceleration], axis=1),
            discretization_scheme=tc.DiscretizationType.Interpolation))
    if limits.torque is not None:
        constraints.append(tc.JointTorqueConstraint(
            inv_dyn, np.stack([-limits.torque, limits.torque], axis=1),
            np.zeros(7),
            discretization_scheme=tc.DiscretizationType.Interpolation))
    algorithm = toppra.algorithm.TOPPRA(constraints, geometric,
                                        gridpoints=grid,
                                        solver_wrapper="seidel")
    built = time.perf_counter()
    dynamics_in_build = inv_dyn.seconds
    _, sd, _ = algorithm.compute_parameterization(0.0, 0.0)
    done = time.perf_counter()
    if sd is None:
        raise RuntimeError("toppra found no parameterization")
    dynamics = inv_dyn.seconds
    return (np.asarray(sd) ** 2, dynamics,
            built - tic - dynamics_in_build,
            done - built - (dynamics - dynamics_in_build), None)


def run_drake_toppra(path, grid, limits, plant):
    tic = time.perf_counter()
    q_of_s = PiecewisePolynomial.CubicHermite(
        path.s, path.q.T, path.velocity(path.s).T)  # the same cubics
    solver = Toppra(q_of_s, plant, grid)
    solver.AddJointVelocityLimit(-limits.velocity, limits.velocity)
    if limits.acceleration is not None:
        solver.AddJointAccelerationLimit(-limits.acceleration,
                                         limits.acceleration,
                                         ToppraDiscretization.kInterpolation)
    if limits.torque is not None:
        solver.AddJointTorqueLimit(-limits.torque, limits.torque,
                                   ToppraDiscretization.kInterpolation)
    built = time.perf_counter()
    s_of_t = solver.SolvePathParameterization()
    done = time.perf_counter()
    if s_of_t is None:
        raise RuntimeError("Drake's Toppra found no parameterization")
    times = np.array(s_of_t.get_segment_times())
    s_knots = np.array([s_of_t.value(t)[0, 0] for t in times])
    if times.size != grid.size or np.max(np.abs(s_knots - grid)) > 1e-9:
        raise RuntimeError("Drake's Toppra: s(t) breaks are not the grid")
    sd = np.array([s_of_t.EvalDerivative(t, 1)[0, 0] for t in times])
    # the dynamics are inside AddJointTorqueLimit, counted as build
    return np.maximum(sd, 0.0) ** 2, float("nan"), built - tic, done - built, \
        s_of_t.end_time() - s_of_t.start_time()


# --------------------------------------------------------------------------
# The same check for everyone


class Checker:
    """Limits evaluated at the grid points (both intervals' s̈) and at
    INSIDE points within every interval, with our rigid-body model."""

    def __init__(self, path, grid, limits, plant, context, base_grid=None):
        """``base_grid``: the grid the contact windows are defined on (a
        contact's nearest grid point and j neighbours on each side; default
        ``grid``; the refinement keeps their s ranges)."""
        self.grid, self.limits = grid, limits
        K = grid.size - 1
        frac = np.arange(1, INSIDE + 1) / (INSIDE + 1)
        self.inner = (grid[:-1, None] + np.diff(grid)[:, None] * frac)
        self.frac = frac
        s_all = np.concatenate([grid, self.inner.ravel()])
        dq, ddq = path.velocity(s_all), path.acceleration(s_all)
        self.dq, self.ddq = dq[:K + 1], ddq[:K + 1]
        self.dq_in = dq[K + 1:].reshape(K, INSIDE, 7)
        self.ddq_in = ddq[K + 1:].reshape(K, INSIDE, 7)
        self.terms = None
        if limits.torque is not None:
            m, c, g = plan.path_torque_coefficients(
                plant, path.position(s_all), dq, ddq, context)
            self.terms = (m[:K + 1], c[:K + 1], g[:K + 1],
                          m[K + 1:].reshape(K, INSIDE, 7),
                          c[K + 1:].reshape(K, INSIDE, 7),
                          g[K + 1:].reshape(K, INSIDE, 7))
        self.contact = None
        if limits.contact_speed is not None and path.contacts:
            base = grid if base_grid is None else base_grid
            n_base, j = base.size - 1, limits.contact_neighbors
            rows, inner = {}, {}
            for contact in path.contacts:
                k = int(np.argmin(np.abs(base - contact.s)))
                lo, hi = base[max(0, k - j)], base[min(n_base, k + j)]
                for i in np.flatnonzero((grid >= lo) & (grid <= hi)):
                    rows.setdefault(int(i), contact.normal)
                    # inside the intervals of the window
                    if i < K and grid[i + 1] <= hi:
                        inner.setdefault(int(i), contact.normal)
            idx = np.array(sorted(rows), dtype=int)
            zeta = plan.contact_speed_coefficients(
                plant, path.position(grid[idx]), self.dq[idx],
                [rows[i] for i in idx], context)
            inner_idx = np.array(sorted(inner), dtype=int)
            s_in = self.inner[inner_idx].ravel()
            zeta_in = plan.contact_speed_coefficients(
                plant, path.position(s_in), path.velocity(s_in),
                [inner[i] for i in inner_idx for _ in frac], context)
            self.contact = (idx, zeta, inner_idx,
                            zeta_in.reshape(-1, INSIDE))

    def worst(self, b):
        """(largest violation at the grid, inside the intervals), in % of
        the limit (0 when every limit holds), and the grid index of the
        largest ratio |value|/limit at the grid."""
        lim = self.limits
        b = np.maximum(b, 0.0)
        a = np.diff(b) / (2 * np.diff(self.grid))
        b_in = b[:-1, None] + (b[1:] - b[:-1])[:, None] * self.frac
        sd, sd_in = np.sqrt(b), np.sqrt(b_in)
        at = np.max(np.abs(self.dq) * sd[:, None] / lim.velocity, axis=1)
        inside = [np.max(np.abs(self.dq_in) * sd_in[..., None]
                         / lim.velocity)]

        def second_order(m, c, g, m_in, c_in, g_in, limit):
            left = m[:-1] * a[:, None] + c[:-1] * b[:-1, None] + g[:-1]
            right = m[1:] * a[:, None] + c[1:] * b[1:, None] + g[1:]
            mid = m_in * a[:, None, None] + c_in * b_in[..., None] + g_in
            at[:-1] = np.maximum(at[:-1], np.max(np.abs(left) / limit, 1))
            at[1:] = np.maximum(at[1:], np.max(np.abs(right) / limit, 1))
            inside.append(np.max(np.abs(mid) / limit))

        if lim.acceleration is not None:
            zero = np.zeros_like(self.dq)
            second_order(self.dq, self.ddq, zero, self.dq_in, self.ddq_in,
                         np.zeros_like(self.dq_in), lim.acceleration)
        if self.terms is not None:
            second_order(*self.terms, lim.torque)
        if self.contact is not None:
            idx, zeta, inner_idx, zeta_in = self.contact
            at[idx] = np.maximum(at[idx], np.abs(zeta) * sd[idx]
                                 / lim.contact_speed)
            if inner_idx.size:
                inside.append(np.max(np.abs(zeta_in) * sd_in[inner_idx])
                              / lim.contact_speed)
        return (100 * max(0.0, at.max() - 1.0),
                100 * max(0.0, max(inside) - 1.0), int(np.argmax(at)))


# --------------------------------------------------------------------------


def _check_time(out):
    extra = out[4]
    return extra.check_time if isinstance(extra, plan.TOPPResult) else \
        float("nan")


def _total(out):
    """dynamics + build + solve (+ our check between grid points), s."""
    return sum(x for x in (*out[1:4], _check_time(out)) if np.isfinite(x))


def best_of(repeats, fn):
    """The run with the smallest total time; None when the method fails."""
    best = None
    for _ in range(repeats):
        try:
            out = fn()
        except RuntimeError as error:
            print(f"    failed: {error}", flush=True)
            return None
        total = _total(out)
        if best is None or total < best[0]:
            best = (total, out)
    return best[1]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5,
                        help="runs per measurement at K < 3000 (the best is "
                        "reported) (default: %(default)s)")
    parser.add_argument("--repeats-large", type=int, default=3,
                        help="runs per measurement at K ≥ 3000 "
                        "(default: %(default)s)")
    parser.add_argument("--sizes", type=int, nargs="+", default=SIZES,
                        help="grid sizes K (default: %(default)s)")
    parser.add_argument("--no-write", action="store_true",
                        help="print only, do not update RESULTS.md")
    parser.add_argument("--section", choices=("all", "issue7", "fr3"),
                        default="all",
                        help="issue7: ours vs toppra vs Drake's Toppra; "
                        "fr3: the complete FR3 limit set at 1 kHz (issue "
                        "16) (default: %(default)s)")
    parser.add_argument("--fr3-sizes", type=int, nargs="+",
                        default=FR3_SIZES,
                        help="grid sizes K of the fr3 section (default: "
                        "%(default)s)")
    args = parser.parse_args(argv)
    logging.getLogger("toppra").setLevel(logging.ERROR)
    if args.section in ("all", "fr3"):
        fr3_section(args)
    if args.section == "fr3":
        return 0
    path = seeded_path()
    plant = robot.MakeFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    rows, bars_data = [], {}
    for case in CASES:
        limits = case_limits(case)
        for K in args.sizes:
            grid = np.linspace(0.0, 1.0, K)
            repeats = args.repeats if K < 3000 else args.repeats_large
            checker = Checker(path, grid, limits, plant, context)
            methods = {
                "ours LP": lambda: run_ours(path, grid, limits, "lp", plant,
                                            context),
                "ours SOCP": lambda: run_ours(path, grid, limits, "time",
                                              plant, context),
            }
            if case != "d":
                methods["toppra"] = lambda: run_toppra(path, grid, limits,
                                                       plant)
                methods["Drake Toppra"] = lambda: run_drake_toppra(
                    path, grid, limits, plant)
            for name, fn in methods.items():
                row = measure(case, K, name, fn, repeats, grid, checker,
                              path, limits, plant, context)
                rows.append(row)
                if not row.get("failed"):
                    bars_data[(case, K, name)] = row
    taught = taught_path()
    # Experiment C with the paper's limits
    limits = WipingSetup(limit_set="paper").limits()
    grid = plan.make_grid(taught, "knots")
    checker = Checker(taught, grid, limits, plant, context)
    methods = {
        "ours LP, grid only": lambda: run_ours(
            taught, grid, limits, "lp", plant, context, refinement=None),
        "ours LP": lambda: run_ours(taught, grid, limits, "lp", plant,
                                    context),
        "ours SOCP": lambda: run_ours(taught, grid, limits, "time", plant,
                                      context),
        "ours LP, exact check": lambda: run_ours(
            taught, grid, limits, "lp", plant, context,
            refinement=plan.Refinement(screen=False, margin=0.0)),
    }
    for name, fn in methods.items():
        row = measure("e", grid.size, name, fn, args.repeats, grid, checker,
                      taught, limits, plant, context)
        rows.append(row)
        bars_data[("e", grid.size, name)] = row
    markdown = report(rows, bars_data, args)
    print(markdown)
    if not args.no_write:
        print("wrote", update_section("topp", markdown))
    return 0


def measure(case, K, name, fn, repeats, grid, checker, path, limits, plant,
            context):
    """One table row: the best of ``repeats`` runs, checked on the grid the
    method returned b on."""
    outcome = best_of(repeats, fn)
    if outcome is None:
        return dict(case=case, K=K, method=name, failed=True)
    b, dyn, build, solve, extra = outcome
    refinement = None
    s = grid
    if isinstance(extra, plan.TOPPResult):
        refinement = extra.refinement
        if extra.s.size != grid.size:  # points were inserted
            s = extra.s
            checker = Checker(path, s, limits, plant, context,
                              base_grid=grid)
    T = reconstruct_time(s, b)[-1]
    at_grid, inside, worst_at = checker.worst(b)
    check = _check_time(outcome)
    row = dict(case=case, K=K, method=name, dyn=dyn, build=build,
               solve=solve, check=check, total=_total(outcome), T=T,
               at_grid=at_grid, inside=inside, worst_at=worst_at,
               extra=extra, points=s.size, refinement=refinement)
    print(f"({case}) K={K:5d} {name:12s} dyn {1e3 * dyn:8.2f} "
          f"build {1e3 * build:8.2f} solve {1e3 * solve:9.2f} "
          f"check {1e3 * check:7.2f} total {1e3 * row['total']:9.2f} ms  "
          f"T {T:.6f} s  viol grid {at_grid:.3f} % inside {inside:.3f} %"
          + (f"  ({s.size} points)" if s.size != grid.size else ""),
          flush=True)
    return row


def _ms(x):
    return "—" if not np.isfinite(x) else f"{1e3 * x:.2f}"


def _load_note() -> str:
    """The load average at the end of the run (1 ≈ this process alone)."""
    import os
    one, five, _ = os.getloadavg()
    return (f"Load average at the end: {one:.1f} (1 min), {five:.1f} "
            "(5 min).")


def report(rows, data, args):
    lines = [
        "## TOPP (issue 7): ours vs toppra vs Drake's Toppra",
        "",
        f"Measured {machine()}; `benchmarks/topp.py --repeats "
        f"{args.repeats} --repeats-large {args.repeats_large}` (best of "
        f"{args.repeats} runs, {args.repeats_large} at K ≥ 3000). "
        f"{_load_note()} Absolute times vary with what else runs on the "
        "machine; the comparisons are within one run.",
        "",
        "Same seeded FR3 path (60 knots, with the wiping tool), same uniform "
        "grid of K points, same cubic spline, same interpolation scheme "
        "(every limit at both ends of each interval) for every method; "
        "toppra's torque constraint calls Drake's inverse dynamics. "
        "Times include the dynamics terms (toppra: time inside its "
        "`inv_dyn` calls; Drake's Toppra computes them inside "
        "`AddJointTorqueLimit`, counted as build). Traversal time from each "
        "method's ṡ² at the grid with t_{k+1} = t_k + 2Δs/(ṡ_k + ṡ_{k+1}). "
        "Violation: largest excess over a limit in % of it, at the grid "
        "(with the s̈ of both intervals meeting there) and at 4 points "
        "inside every interval, with our rigid-body model. Ours includes "
        "the check of every limit between grid points (`check ms`; "
        "`solve_topp`'s default `Refinement()`: 0.5 % at 7 points inside "
        "every interval, grid points inserted where exceeded); on these "
        "smooth paths it inserts nothing — the answer is the grid "
        "solution's — except where K shows \"(+n)\": n points inserted.",
        "",
    ]
    for case, title in CASES.items():
        lines += [f"### ({case}) {title}", "",
                  "| K | method | dynamics ms | build ms | solve ms | check "
                  "ms | total ms | traversal s | viol. grid % | viol. inside "
                  "% |",
                  "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            if r["case"] != case:
                continue
            if r.get("failed"):
                lines.append(f"| {r['K']} | {r['method']} | no solution "
                             "(reported failure) | | | | | | | |")
                continue
            extra = r["points"] - r["K"]
            size = f"{r['K']} (+{extra})" if extra else f"{r['K']}"
            lines.append(
                f"| {size} | {r['method']} | {_ms(r['dyn'])} | "
                f"{_ms(r['build'])} | {_ms(r['solve'])} | {_ms(r['check'])} | "
                f"{_ms(r['total'])} | {r['T']:.6f} | {r['at_grid']:.3f} | "
                f"{r['inside']:.3f} |")
        lines.append("")
    lines += taught_table(rows)
    lines += bars(data, args)
    return "\n".join(lines)


def taught_table(rows):
    out = [
        "### (e) taught path: Experiment C's wiping demonstration (ours)",
        "",
        "tests/data/wiping_path.npz: the 350 knots `extract_path` makes of "
        "the simulated 17 s wiping demonstration (three touch-downs on the "
        "pipe, near-stops at the contacts), the paper's q̇_max and τ_max, "
        "ζ̇_max = 0.01 m/s with j = 3; grid = the knots. Its corners defeat "
        "the interpolation discretization: the grid solution exceeds the "
        "limits between grid points by the margin shown (the torque of "
        "joint 3 by 2.7× at its worst), which the refinement removes by "
        "inserting grid points. \"exact check\": `Refinement(screen=False)`,"
        " the torque at every check point from the exact dynamics.",
        "",
        "| method | grid points | rounds | inserted | exact check points | "
        "dynamics ms | build ms | solve ms | check ms | total ms | traversal "
        "s | viol. grid % | viol. inside % |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["case"] != "e" or r.get("failed"):
            continue
        report = r["refinement"]
        if report is None:
            refined = "— | — | —"
        else:
            refined = (f"{report.rounds} | {report.inserted} | "
                       f"{report.exact_points}")
        out.append(
            f"| {r['method']} | {r['points']} | {refined} | "
            f"{_ms(r['dyn'])} | {_ms(r['build'])} | {_ms(r['solve'])} | "
            f"{_ms(r['check'])} | {_ms(r['total'])} | {r['T']:.6f} | "
            f"{r['at_grid']:.3f} | {r['inside']:.3f} |")
    out.append("")
    return out


def bars(data, args):
    def get(case, K, name):
        return data.get((case, K, name))

    out = ["### Bars", "", "| bar | measured | result |", "|---|---|---|"]

    def bar(text, measured, ok):
        out.append(f"| {text} | {measured} | {'PASS' if ok else 'FAIL'} |")

    for name in ("ours LP", "ours SOCP"):
        r = get("d", 350, name)
        if r:
            # The issue's bar: build + solve including the dynamics terms.
            issue_bar = r["dyn"] + r["build"] + r["solve"]
            bar(f"(d) K = 350, {name}: build + solve incl. dynamics ≤ 10 ms",
                f"{1e3 * issue_bar:.2f} ms", issue_bar <= 0.010)
            bar(f"(d) K = 350, {name}, stricter: the same plus the check "
                "between grid points ≤ 10 ms",
                f"{1e3 * r['total']:.2f} ms", r["total"] <= 0.010)
    for case, word in (("b", "faster than"), ("c", "no slower than")):
        ref = get(case, 350, "toppra")
        for name in ("ours LP", "ours SOCP"):
            r = get(case, 350, name)
            if r and ref:
                bar(f"({case}) K = 350, {name} {word} toppra",
                    f"{1e3 * r['total']:.2f} vs {1e3 * ref['total']:.2f} ms",
                    r["total"] < ref["total"] if case == "b"
                    else r["total"] <= ref["total"])
    worst, where = 0.0, ""
    for (case, K, name), r in data.items():
        ref = get(case, K, "toppra")
        if ref and name.startswith("ours"):
            d = abs(r["T"] / ref["T"] - 1) * 100
            if d > worst:
                worst, where = d, f"({case}) K = {K}, {name}"
    if any(get(c, K, "toppra") for c in "abc" for K in args.sizes):
        bar("traversal time equal to toppra's within 0.05 % (a–c, all K)",
            f"largest difference {worst:.4f} % ({where})", worst <= 0.05)
    for name in ("ours LP", "ours SOCP"):
        r = get("b", 10000, name)
        if r:
            bar(f"(b) K = 10,000, {name} ≤ 300 ms",
                f"{1e3 * r['total']:.1f} ms", r["total"] <= 0.300)
    for (case, K, name), r in data.items():
        if case == "e" and name in ("ours LP", "ours SOCP"):
            bar(f"(e) taught path, {name}: every limit within 1 % inside "
                "every interval", f"{r['inside']:.3f} % at worst "
                f"({r['refinement'].inserted} points inserted, "
                f"{1e3 * r['total']:.1f} ms)", r["inside"] <= 1.0)
    sizes = sorted(K for K in args.sizes if get("b", K, "ours LP"))
    if len(sizes) >= 3:
        for name in ("ours LP", "ours SOCP"):
            t = np.array([get("b", K, name)["total"] for K in sizes])
            slope = np.polyfit(np.log(sizes[1:]), np.log(t[1:]), 1)[0]
            bar(f"(b) {name}: near-linear growth in K (log-log slope, K ≥ "
                f"{sizes[1]})", f"{slope:.2f}", slope <= 1.2)
    out.append("")
    last = get("b", 350, "Drake Toppra")
    if last:
        where = "the last grid point" if last["worst_at"] == 349 else \
            f"grid index {last['worst_at']}"
        out.append(
            "Drake's Toppra with its default interpolation scheme: on (b) at "
            f"K = 350 it reports {last['extra']:.6f} s and exceeds a limit "
            f"by {last['at_grid']:.3f} %, worst at {where} (it does not "
            "check the last grid point).")
    out.append("")
    out.append(
        "The SOCP (the paper's exact time objective) gives the LP's profile "
        "(within 1e-7 where pins apply, within 0.01 % in time where torque "
        "binds along the path) at 2–5× the solve time of the LP, which is "
        "why `solve_topp` defaults to the LP. OSQP (LP only) is not in the "
        "table: first order, it needs tens of thousands of iterations where "
        "torque binds along the path.")
    return out


# --------------------------------------------------------------------------
# Issue 16: the complete FR3 limit set, checked at 1 kHz as the robot checks

FR3_SIZES = (100, 350, 1000, 3000)
FR3_CONTACT = {"seeded": (0.03, 2), "taught": (0.01, 3)}  # ζ̇_max, j
RUCKIG_TAIL = 5.0  # s: Ruckig may lag the reference by at most this


def fr3_limits(which):
    speed, j = FR3_CONTACT[which]
    return plan.TOPPLimits.preset("fr3", contact_speed=speed,
                                  contact_neighbors=j)


class TcpCurve:
    """The TCP positions of a path, densely sampled (for the deviation of
    a stream from it, and each contact's TCP point)."""

    def __init__(self, path, plant, n=20000):
        from scipy.spatial import cKDTree
        self.plant, self.context = plant, plant.CreateDefaultContext()
        self.s = np.linspace(0.0, 1.0, n)
        self.points = self.tcp(path.position(self.s))
        self.tree = cKDTree(self.points)
        self.contacts = [(c, self.tcp(path.position(np.array([c.s])))[0])
                         for c in path.contacts]

    def tcp(self, q):
        frame = robot.GetTcpFrame(self.plant)
        out = np.empty((q.shape[0], 3))
        for k, q_k in enumerate(q):
            self.plant.SetPositions(self.context, q_k)
            out[k] = frame.CalcPoseInWorld(self.context).translation()
        return out

    def deviation(self, q):
        """Largest distance of the stream's TCP from the path's, m."""
        p = self.tcp(q)
        return float(np.max(self.tree.query(p)[0])), p

    def stream_contacts(self, p, period):
        """A StreamContact at the sample nearest to each contact's TCP
        point (the stream's TCP positions ``p``)."""
        from kinteach_drake import execute
        return [execute.StreamContact(
            float(np.argmin(np.linalg.norm(p - point, axis=1)) * period),
            c.normal, c.kind) for c, point in self.contacts]


def fr3_ours(path, K, limits, plant, context, *, lower_bound=False):
    """Ours: the TOPP (dynamics, build, all SCP iterations, the check
    between grid points), the 1 kHz stream and its check. lower_bound:
    without jerk and torque rate, the bang-bang profile (no continuity)."""
    from kinteach_drake import execute
    tic = time.perf_counter()
    if lower_bound:
        # on the grid of the smooth profile (the same contact windows)
        grid = plan.smooth_grid(path, plan.make_grid(path, K))
        r = plan.solve_topp(path, limits=limits.without("jerk",
                                                        "torque_rate"),
                            grid=grid, plant=plant, context=context,
                            profile="bang-bang",
                            refinement=plan.Refinement(margin=0.0))
    else:
        r = plan.solve_topp(path, limits=limits, grid=K, plant=plant,
                            context=context)
    topp = time.perf_counter() - tic
    traj = plan.resample(path, r)
    check = execute.check_trajectory(traj, limits, plant=plant,
                                     contacts=execute.contacts_of(path, r))
    total = time.perf_counter() - tic
    return {"q": traj.q, "T": r.traversal_time, "topp": topp,
            "total": total, "check": check, "result": r}


def fr3_toppra(path, K, limits, plant, *, ruckig=False):
    """toppra with velocity, acceleration and torque (it cannot take jerk,
    the torque rate or the position-dependent velocity: the constant
    q̇_max), resampled at 1 kHz (its s̈ is constant on each interval);
    with ``ruckig``, then Ruckig as an online jerk-limited filter that
    tracks each 1 kHz sample (q, q̇, q̈ as its target, the FR3's velocity,
    acceleration and jerk limits), until it reaches the end."""
    tic = time.perf_counter()
    grid = np.linspace(0.0, 1.0, K)
    b, *_ = run_toppra(path, grid, limits, plant)

    class Profile:
        s = grid
    Profile.b = np.maximum(b, 0.0)
    traj = plan.resample(path, Profile)
    q = traj.q
    if ruckig:
        from ruckig import InputParameter, OutputParameter, Result, Ruckig
        otg = Ruckig(7, 1e-3)
        inp, out = InputParameter(7), OutputParameter(7)
        inp.current_position = list(traj.q[0])
        inp.current_velocity = [0.0] * 7
        inp.current_acceleration = [0.0] * 7
        inp.max_velocity = list(limits.velocity)
        inp.max_acceleration = list(limits.acceleration)
        inp.max_jerk = list(limits.jerk)
        stream = [traj.q[0]]
        n = traj.t.size
        for k in range(1, n + int(RUCKIG_TAIL * 1000)):
            i = min(k, n - 1)
            # toppra's interpolation scheme lets the reference exceed a
            # limit between grid points by a little; Ruckig refuses such
            # targets, so they are clipped to its limits
            inp.target_position = list(traj.q[i])
            inp.target_velocity = list(np.clip(
                traj.dq[i], -limits.velocity, limits.velocity))
            inp.target_acceleration = list(np.clip(
                traj.ddq[i], -limits.acceleration, limits.acceleration))
            result = otg.update(inp, out)
            if result not in (Result.Working, Result.Finished):
                raise RuntimeError(f"Ruckig: {result}")
            stream.append(np.array(out.new_position))
            out.pass_to_input(inp)
            if k >= n - 1 and np.max(np.abs(stream[-1] - traj.q[-1])) \
                    < 1e-9 and np.max(np.abs(out.new_velocity)) < 1e-9:
                break
        q = np.array(stream)
    total = time.perf_counter() - tic
    return {"q": q, "T": (q.shape[0] - 1) * 1e-3, "topp": total,
            "total": total}


def fr3_measure(name, fn, repeats, curve, limits, plant):
    """The best of ``repeats`` runs (smallest total time), with the
    stream's deviation from the path, its contact speeds and its check
    (for ours already inside the timed run)."""
    from kinteach_drake import execute
    best = None
    for _ in range(repeats):
        try:
            out = fn()
        except RuntimeError as error:
            print(f"    {name} failed: {error}", flush=True)
            return {"method": name, "failed": str(error)}
        if best is None or out["total"] < best["total"]:
            best = out
    deviation, p = curve.deviation(best["q"])
    contacts = curve.stream_contacts(p, 1e-3)
    check = execute.check_command_stream(best["q"], limits, plant=plant,
                                         contacts=contacts)
    best.update(method=name, deviation=deviation, stream_check=check)
    return best


def fr3_section(args):
    plant = robot.MakeFr3Plant(with_tool=True)
    context = plant.CreateDefaultContext()
    rows = []
    for which, path in (("seeded", seeded_path()), ("taught", taught_path())):
        limits = fr3_limits(which)
        curve = TcpCurve(path, plant)
        for K in args.fr3_sizes:
            repeats = args.repeats if K < 3000 else args.repeats_large
            print(f"fr3 {which} K = {K}", flush=True)
            methods = {
                "ours (fr3)": lambda: fr3_ours(path, K, limits, plant,
                                               context),
                "ours without jerk, torque rate, continuity (lower bound)":
                    lambda: fr3_ours(path, K, limits, plant, context,
                                     lower_bound=True),
                "toppra (v, a, τ)": lambda: fr3_toppra(
                    path, K, limits, plant),
                "toppra + Ruckig": lambda: fr3_toppra(
                    path, K, limits, plant, ruckig=True),
            }
            for name, fn in methods.items():
                row = fr3_measure(name, fn, 1 if "toppra" in name
                                  else repeats, curve, limits, plant)
                row.update(path=which, K=K)
                rows.append(row)
                if not row.get("failed"):
                    print(f"  {name}: {row['T']:.4f} s, "
                          f"{1e3 * row['total']:.1f} ms, worst "
                          f"{row['stream_check'].worst:.3f}", flush=True)
    markdown = fr3_report(rows, args)
    print(markdown)
    if not args.no_write:
        print("wrote", update_section("topp-fr3", markdown))


def _worst_of(check, name):
    ratio = check.ratio.get(name)
    return "—" if ratio is None or not np.size(ratio) else \
        f"{float(np.max(ratio)):.3f}"


def fr3_report(rows, args):
    names = ("position", "velocity", "acceleration", "jerk", "torque",
             "torque_rate", "contact_speed")
    lines = [
        "## TOPP under the FR3's complete limit set, checked at 1 kHz "
        "(issue 16)",
        "",
        f"Measured {machine()}; `benchmarks/topp.py --section fr3 --repeats "
        f"{args.repeats} --repeats-large {args.repeats_large}` (ours: best "
        f"of {args.repeats} runs, {args.repeats_large} at K ≥ 3000; toppra "
        f"and Ruckig: one run). {_load_note()} The machine's 2 cores are "
        "shared with other work: absolute times are noisy.",
        "",
        "Paths: the seeded FR3 path (60 knots; contacts at knots 20 and 40, "
        "ζ̇_max = 0.03 m/s, j = 2) and the taught wiping path of Experiment "
        "C (350 knots, 6 contact transitions, ζ̇_max = 0.01 m/s, j = 3). "
        "Grids: K uniform points; ours and its lower bound add the path's "
        "knots (`plan.smooth_grid`: the smooth profile needs q‴ constant "
        "between grid points), and the refinement inserts points where a "
        "limit comes within half the margin (column \"grid points\": the "
        "final grid). The lower bound: the bang-bang profile of issue 7 "
        "(s̈ constant per interval, no jerk or torque-rate limit, no "
        "continuity) with its 0.5 % tolerance. Limits: the `fr3` preset (position, "
        "velocity with the position-dependent formula, acceleration 10 "
        "rad/s², jerk 5000 rad/s³, torque 87/12 N·m, torque rate 1000 "
        "N·m/s) and the contact speed. Every stream is checked by "
        "`execute.check_command_stream` (what `kinteach check` runs): "
        "backward differences of the 1 kHz positions with the robot at "
        "rest before and after, torques from Drake's inverse dynamics; "
        "each contact's speed at the stream sample nearest to its TCP "
        "point. Columns are the worst ratio |value|/limit over all joints "
        "(> 1: violated). Deviation: the largest distance of the stream's "
        "TCP from the taught path's TCP curve (20,000 samples). Time: ours "
        "= the TOPP (dynamics, build, every SCP iteration, the check "
        "between grid points) + resampling + the 1 kHz check; toppra: its "
        "setup and solve + resampling; + Ruckig: and the 1 kHz Ruckig "
        "loop. toppra takes the constant q̇_max (it has no position-"
        "dependent limit), acceleration and torque; it cannot take jerk "
        "or the torque rate.",
        "",
        "| path | K | method | grid points | SCP iterations | time ms | "
        "traversal s | deviation mm | contact speeds mm/s | "
        + " | ".join(n.replace("_", " ") for n in names) + " |",
        "|---|---:|---|---:|---:|---:|---:|---:|---|"
        + "---:|" * len(names)]
    for r in rows:
        if r.get("failed"):
            lines.append(f"| {r['path']} | {r['K']} | {r['method']} | "
                         f"failed: {r['failed']} |" + " |" * (5 + len(names)))
            continue
        result = r.get("result")
        points = result.s.size if result is not None else r["K"]
        its = result.iterations if result is not None and \
            result.profile == "smooth" else "—"
        check = r["stream_check"]
        speeds = check.value.get("contact_speed", np.zeros(0))
        lines.append(
            f"| {r['path']} | {r['K']} | {r['method']} | {points} | {its} | "
            f"{1e3 * r['total']:.1f} | {r['T']:.4f} | "
            f"{1e3 * r['deviation']:.3f} | "
            + ", ".join(f"{1e3 * abs(v):.1f}" for v in speeds) + " | "
            + " | ".join(_worst_of(check, n) for n in names) + " |")
    lines += ["", "### Bars", "", "| bar | measured | result |",
              "|---|---|---|"]

    def get(path, K, method):
        for r in rows:
            if (r["path"], r["K"], r["method"]) == (path, K, method) and \
                    not r.get("failed"):
                return r
        return None

    def bar(text, measured, ok):
        lines.append(f"| {text} | {measured} | "
                     f"{'PASS' if ok else 'FAIL'} |")

    for path in ("seeded", "taught"):
        for K, limit in ((350, 0.030), (3000, 0.300)):
            r = get(path, K, "ours (fr3)")
            if r:
                bar(f"{path} path, K = {K}, full fr3 set: TOPP + all "
                    f"iterations + 1 kHz check ≤ {1e3 * limit:.0f} ms",
                    f"{1e3 * r['total']:.1f} ms (TOPP {1e3 * r['topp']:.1f}"
                    f" ms)", r["total"] <= limit)
    worst, where = 0.0, ""
    for K in args.fr3_sizes:
        ours = get("seeded", K, "ours (fr3)")
        low = get("seeded", K, "ours without jerk, torque rate, continuity "
                  "(lower bound)")
        if ours and low:
            ratio = ours["T"] / low["T"]
            if ratio > worst:
                worst, where = ratio, f"K = {K}"
    if where:
        bar("seeded path: traversal ≤ 1.10 × the lower bound (every K)",
            f"largest {worst:.4f} × ({where})", worst <= 1.10)
    ours = [r for r in rows if r["method"] == "ours (fr3)"
            and not r.get("failed")]
    bad = [r for r in ours if not r["stream_check"].passed]
    bar("zero violations for ours (every path and K, every quantity at "
        "1 kHz)", f"{len(bad)} of {len(ours)} streams violate"
        + ("" if not bad else " (" + ", ".join(
            f"{r['path']} K = {r['K']}: worst "
            f"{r['stream_check'].worst:.4f}" for r in bad) + ")"),
        not bad and len(ours) > 0)
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
