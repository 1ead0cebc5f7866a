"""The damping law in one dimension (paper §IV-A, Fig. 2).

``kinteach experiment damping-law --out DIR`` writes

* ``fig2.png``: d(ξ) over ξ ∈ [ξ1, ξ0] with δ = 1 for h1–h5 (Fig. 2);
* ``stop_1d.png``: ξ(t) and ξ̇(t) of the open-loop stop (eqs. 6, 9) for each
  profile from the same initial state;
* ``summary.json``: the parameters and, per profile, δ (eq. 9), the arrival
  time and its Appendix bound, and the closed-loop (eq. 10) touch-down speeds
  for several approach speeds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp

from kinteach_drake.errors import KinteachError
from kinteach_drake.fileio import ensure_output_dir, save_figure, write_json
from kinteach_drake.teach import damping


@dataclasses.dataclass(frozen=True)
class DampingLawParameters:
    """The 1-D set-up. The closed loop (eq. 10) measures ζ = ξ − ξ1 and uses
    ϱ = eta, p_ths = xi0 − xi1, v_ths = xi_dot1 and eps."""

    eta: float = 5.0            # kg, moving mass
    xi0: float = 0.2            # m, start of the braking phase (p_ths)
    xi1: float = 0.0            # m, the surface
    xi_dot0: float = -0.5       # m/s, speed at xi0
    xi_dot1: float = -0.002     # m/s, touch-down speed (v_ths)
    eps: float = 1e-4           # m, safeguard distance of eq. 10
    # m/s, closed-loop approach speeds |ζ̇(p_ths)|
    approach_speeds: tuple[float, ...] = (0.05, 0.2, 0.5, 1.0, 1.5)
    probe_distance: float = 1e-3  # m, where the touch-down speed is read

    def __post_init__(self):
        damping.damping_coefficient(self.eta, self.xi0, self.xi1,
                                    self.xi_dot0, self.xi_dot1,
                                    damping.PROFILES["h1"])  # validates
        speeds = np.asarray(self.approach_speeds, dtype=float)
        if speeds.ndim != 1 or not np.all(np.isfinite(speeds) & (speeds > 0)):
            raise ValueError("approach_speeds: must be a sequence of positive "
                             "speeds (m/s)")
        if not 0.0 < self.eps < self.probe_distance < self.xi0 - self.xi1:
            raise ValueError("probe_distance: must satisfy 0 < eps < "
                             "probe_distance < xi0 - xi1 (m)")


def configure_parser(parser):
    parser.add_argument("--out", default="out/damping_law",
                        help="output folder")


def run(args) -> int:
    out = ensure_output_dir(args.out, argument="--out")
    summary = run_damping_law(out)
    print(f"{'profile':8} {'delta N·s/m':>12} {'t1-t0 s':>9} "
          f"{'bound s':>8}  touch-down speed at 1 mm, m/s")
    for name, row in summary["profiles"].items():
        speeds = " ".join(f"{c['speed_at_probe']:.4f}"
                          for c in row["closed_loop"])
        print(f"{name:8} {row['delta']:12.3f} {row['arrival_time']:9.3f} "
              f"{row['arrival_time_bound']:8.1f}  {speeds}")
    print(f"wrote {out / 'fig2.png'}, {out / 'stop_1d.png'}, "
          f"{out / 'summary.json'}")
    return 0


def run_damping_law(out_dir,
                    parameters: DampingLawParameters = DampingLawParameters()
                    ) -> dict:
    """Runs the experiment, writes fig2.png, stop_1d.png and summary.json to
    ``out_dir`` and returns the summary."""
    out = ensure_output_dir(out_dir, argument="out_dir")
    p = parameters
    phase = (p.xi0, p.xi1, p.xi_dot0, p.xi_dot1)
    profiles = {}
    for name, profile in damping.PROFILES.items():
        profiles[name] = {
            "delta": damping.damping_coefficient(p.eta, *phase, profile),
            "arrival_time": damping.arrival_time(*phase, profile),
            "arrival_time_bound": damping.arrival_time_bound(*phase),
            "closed_loop": [_closed_loop_touch_down(profile, speed, p)
                            for speed in p.approach_speeds],
        }
    save_figure(_figure_profiles(p), out / "fig2.png")
    save_figure(_figure_stop(p, profiles), out / "stop_1d.png")
    summary = {
        "experiment": "damping-law",
        "parameters": dataclasses.asdict(p),
        "units": {"eta": "kg", "xi0": "m", "xi1": "m", "xi_dot0": "m/s",
                  "xi_dot1": "m/s", "eps": "m", "approach_speeds": "m/s",
                  "probe_distance": "m", "delta": "N·s/m",
                  "arrival_time": "s", "arrival_time_bound": "s",
                  "speed_at_probe": "m/s", "speed_at_surface": "m/s",
                  "time_to_surface": "s"},
        "closed_loop_convention": (
            "zeta = xi - xi1, rho = eta, p_ths = xi0 - xi1, v_ths = xi_dot1, "
            "start at zeta = p_ths with zeta_dot = -approach_speed; speeds "
            "are magnitudes"),
        "profiles": profiles,
    }
    write_json(out / "summary.json", summary)
    return summary


def _closed_loop_touch_down(profile, approach_speed, p):
    """Integrates ϱ ζ̈ = −d*(ζ, ζ̇) ζ̇ (eq. 10) from ζ = p_ths down to the
    surface ζ = 0; returns the speeds at ζ = probe_distance and at ζ = 0."""
    rho, p_ths, v_ths = p.eta, p.xi0 - p.xi1, p.xi_dot1

    def rhs(_, y):
        d = damping.closed_loop_damping(y[0], y[1], rho, p_ths, v_ths,
                                        profile, eps=p.eps)
        return [y[1], -d * y[1] / rho]

    def at_probe(_, y):
        return y[0] - p.probe_distance

    def at_surface(_, y):
        return y[0]
    at_probe.direction = at_surface.direction = -1.0
    at_surface.terminal = True
    solution = solve_ivp(rhs, (0.0, 10.0 * p_ths / -v_ths),
                         [p_ths, -approach_speed], method="DOP853",
                         rtol=1e-10, atol=[1e-13, 1e-13],
                         events=[at_probe, at_surface])
    if solution.status != 1:
        raise KinteachError(f"closed loop with {profile.name} did not reach "
                            f"the surface ({solution.message})")
    return {"approach_speed": approach_speed,
            "speed_at_probe": float(-solution.y_events[0][0][1]),
            "speed_at_surface": float(-solution.y_events[1][0][1]),
            "time_to_surface": float(solution.t_events[1][0])}


def _figure_profiles(p):
    fig = Figure(figsize=(5.0, 3.4))
    ax = fig.add_subplot()
    xi = np.linspace(p.xi1, p.xi0, 401)
    u = np.clip((p.xi0 - xi) / (p.xi0 - p.xi1), 0.0, 1.0)
    for name, profile in damping.PROFILES.items():
        ax.plot(xi, profile.h(u), label=f"{name}: {_LABELS[name]}")
    ax.set_xlabel("ξ (m)")
    ax.set_ylabel("d(ξ) (N·s/m), δ = 1")
    ax.set_title("Damping profiles (Fig. 2): d = δ·h((ξ0 − ξ)/(ξ0 − ξ1))")
    ax.set_xlim(p.xi1, p.xi0)
    ax.invert_xaxis()  # the mass moves from ξ0 (left) to ξ1 (right)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


_LABELS = {"h1": "1", "h2": "√x", "h3": "x", "h4": "x²", "h5": "3x² − 2x³"}


def _figure_stop(p, profiles):
    fig = Figure(figsize=(6.5, 5.0))
    ax_xi, ax_v = fig.subplots(2, 1, sharex=True)
    phase = (p.xi0, p.xi1, p.xi_dot0, p.xi_dot1)
    for name, profile in damping.PROFILES.items():
        duration = profiles[name]["arrival_time"]
        t = np.linspace(0.0, duration, 400)
        xi, xi_dot = damping.trajectory(t, p.eta, *phase, profile)
        line, = ax_xi.plot(t, xi, label=f"{name} (t1 − t0 = {duration:.2f} s)")
        ax_v.plot(t, xi_dot, color=line.get_color())
        ax_v.plot(duration, p.xi_dot1, "o", color=line.get_color(), ms=3)
    ax_v.axhline(p.xi_dot1, color="k", lw=0.8, ls="--",
                 label=r"$\dot{\xi}_1$ (arrival speed)")
    ax_xi.set_ylabel("ξ (m)")
    ax_v.set_ylabel("ξ̇ (m/s)")
    ax_v.set_xlabel("t − t0 (s)")
    ax_xi.set_title(f"1-D stop: η = {p.eta} kg, ξ0 = {p.xi0} m, "
                    f"ξ̇0 = {p.xi_dot0} m/s → ξ1 = {p.xi1} m, "
                    f"ξ̇1 = {p.xi_dot1} m/s", fontsize=9)
    for ax in (ax_xi, ax_v):
        ax.grid(alpha=0.3)
    ax_xi.legend(fontsize=8)
    ax_v.legend(fontsize=8, loc="lower right")
    return fig
