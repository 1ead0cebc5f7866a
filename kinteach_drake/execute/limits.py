"""The independent check of a 1 kHz joint command stream against the
robot's limits, the way the robot sees it: only the commanded positions,
sample by sample.

- velocity, acceleration and jerk are backward finite differences of the
  positions at the stream's period (libfranka's motion-generator checks),
  with the robot at rest before the first and after the last sample; the
  velocity is checked against the position-dependent limit at both ends
  of each step (the smaller);
- torque is Drake's inverse dynamics of the plant, τ = M(q)q̈ + C(q, q̇)q̇ −
  τ_g(q) (``CalcInverseDynamics`` without applied forces, minus
  ``CalcGravityGeneralizedForces``), at each sample with the central
  differences of the positions (aligned in time with the sample), and the
  torque rate is its backward difference — not the TOPP's coefficients;
- position limits at every sample, and the TCP speed along the surface
  normal n at each marked contact (finite difference of the TCP position,
  the larger of the steps into and out of the contact sample).

Every ratio is |value|/limit with no tolerance: the stream passes when
every ratio is ≤ 1.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from kinteach_drake import plan, robot
from kinteach_drake.robot import NUM_JOINTS

QUANTITIES = ("position", "velocity", "acceleration", "jerk", "torque",
              "torque_rate", "contact_speed")
UNITS = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s²",
         "jerk": "rad/s³", "torque": "N·m", "torque_rate": "N·m/s",
         "contact_speed": "m/s"}
# Samples of rest added before the first and after the last command.
REST_COMMANDS = 3


@dataclasses.dataclass(frozen=True)
class StreamContact:
    """A marked contact of a command stream: its time in the stream (s),
    the unit surface normal n (3,) in the base frame (None: unknown, the
    whole TCP speed is checked), and its kind ("touchdown" or
    "liftoff")."""

    time: float
    normal: np.ndarray | None
    kind: str = "touchdown"

    def __post_init__(self):
        if not (robot.is_real(self.time) and np.isfinite(self.time)):
            raise ValueError(f"contacts: time must be a finite number (s), "
                             f"got {self.time!r}")
        if self.kind not in ("touchdown", "liftoff"):
            raise ValueError(f"contacts: kind must be 'touchdown' or "
                             f"'liftoff', got {self.kind!r}")
        if self.normal is not None:
            object.__setattr__(self, "normal", robot.unit_vector(
                self.normal, "contacts: normal"))


@dataclasses.dataclass(frozen=True, eq=False)
class StreamCheck:
    """The worst ratio |value|/limit of each checked quantity.

    Attributes:
        ratio: {quantity: (7,) worst ratio per joint} (contact_speed: one
            value per checked contact).
        time: {quantity: (7,) stream time of each worst ratio, s}.
        value: {quantity: (7,) the value there (signed)}.
        limit: {quantity: (7,) the limit there}.
        samples: number of commands; period: s.
    """

    ratio: dict
    time: dict
    value: dict
    limit: dict
    samples: int
    period: float

    @property
    def worst(self) -> float:
        """The largest ratio of all quantities (0 when none is checked)."""
        return max((float(np.max(r)) for r in self.ratio.values()
                    if np.size(r)), default=0.0)

    @property
    def passed(self) -> bool:
        """Every ratio ≤ 1 (no tolerance)."""
        return self.worst <= 1.0

    def violations(self) -> list:
        """(quantity, joint or contact number (1-based), ratio, time) of
        every ratio > 1, worst first."""
        out = []
        for name, ratio in self.ratio.items():
            for i in np.flatnonzero(np.asarray(ratio) > 1.0):
                out.append((name, int(i) + 1, float(ratio[i]),
                            float(self.time[name][i])))
        return sorted(out, key=lambda v: -v[2])

    def to_dict(self) -> dict:
        """JSON-ready: per quantity the worst ratio, its joint (or contact)
        and time, and the worst ratio of each joint with its time."""
        out = {"passed": self.passed, "worst_ratio": self.worst,
               "samples": self.samples, "period_s": self.period}
        for name, ratio in self.ratio.items():
            ratio = np.asarray(ratio)
            if not ratio.size:
                continue
            i = int(np.argmax(ratio))
            out[name] = {"worst_ratio": float(ratio[i]),
                         "at": int(i) + 1, "time_s": float(self.time[name][i]),
                         "value": float(self.value[name][i]),
                         "limit": float(self.limit[name][i]),
                         "unit": UNITS[name],
                         "per_joint" if name != "contact_speed" else
                         "per_contact": [float(r) for r in ratio],
                         "per_joint_time_s" if name != "contact_speed" else
                         "per_contact_time_s": [float(x) for x in
                                                self.time[name]]}
        return out

    def table(self) -> str:
        """Plain text: one line per quantity, the worst ratio per joint."""
        lines = []
        for name, ratio in self.ratio.items():
            ratio = np.asarray(ratio)
            if not ratio.size:
                continue
            i = int(np.argmax(ratio))
            who = "contact" if name == "contact_speed" else "joint"
            cells = " ".join(f"{r:6.3f}" for r in ratio)
            flag = "  VIOLATED" if ratio[i] > 1.0 else ""
            lines.append(
                f"  {name:<13} {cells}   worst {ratio[i]:.4f} ({who} "
                f"{i + 1}, t = {self.time[name][i]:.3f} s: "
                f"{self.value[name][i]:.4g} of {self.limit[name][i]:.4g} "
                f"{UNITS[name]}){flag}")
        return "\n".join(lines)


def _worst(ratio, t, value, limit):
    """Per joint: worst ratio, its time, value and limit (ratio (n, 7))."""
    k = np.argmax(ratio, axis=0)
    j = np.arange(ratio.shape[1])
    return ratio[k, j], t[k], value[k, j], np.broadcast_to(
        limit, ratio.shape)[k, j]


def _ratio(value, limit):
    """|value|/limit, 0 where both are 0, inf where only the limit is."""
    if np.all(limit > 0):  # the usual case, without errstate's cost
        return np.abs(value) / limit
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.abs(value) / limit
    return np.where((value == 0) & (limit == 0), 0.0, out)


def _position_ratio(q, position):
    """(|q − center|/half-range, the limit on the side q is on) for the
    (2, 7) position limits: 1 at either limit."""
    lower, upper = position
    center, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    # the value reported: the position; the limit: the side it nears
    return np.abs(q - center) / half, np.where(q >= center, upper, lower)


def _velocity_limit(limits, x_from, x_to, v):
    """The velocity limit of the steps x_from → x_to with velocity v (rad/s,
    shapes alike): the constant limit, and with the position-dependent
    formula the smaller of its values at both ends, on the side of v's
    sign."""
    up = np.broadcast_to(limits.velocity, v.shape)
    down = up
    if limits.velocity_formula is not None:
        formula = limits.velocity_formula
        up = np.minimum(up, np.minimum(formula.upper(x_from),
                                       formula.upper(x_to)))
        down = np.minimum(down, -np.maximum(formula.lower(x_from),
                                            formula.lower(x_to)))
    return np.where(v >= 0, up, down)


def check_command_stream(q, limits, *, period: float = 0.001, plant=None,
                         contacts=(), t0: float = 0.0) -> StreamCheck:
    """Checks the joint position commands ``q`` (N, 7) rad, one every
    ``period`` s (1 ms: the FR3's loop), against ``limits`` (a
    ``plan.TOPPLimits``: every limit it holds is checked — position,
    velocity (with its position-dependent formula), acceleration, jerk,
    torque, torque rate, and the contact speed at ``contacts``, a sequence
    of StreamContact; with ``limits.contact_limit_at == "touchdowns"`` only
    touch-downs). ``plant``: the FR3 with the tool (default: the shared
    one). Times in the result are ``t0`` + k·period. See the module
    docstring for how each quantity is formed. Raises ValueError for bad
    input."""
    if not isinstance(limits, plan.TOPPLimits):
        raise ValueError(f"limits: expected a plan.TOPPLimits, got "
                         f"{type(limits).__name__}")
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != NUM_JOINTS or q.shape[0] < 2:
        raise ValueError(f"q: expected (N ≥ 2, 7) joint positions, got "
                         f"shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q: joint positions must be finite")
    if not (robot.is_real(period) and np.isfinite(period) and period > 0):
        raise ValueError(f"period: must be a finite time > 0 s, got "
                         f"{period!r}")
    if plant is None:
        plant = robot.SharedFr3Plant(with_tool=True)
    h = float(period)
    n = q.shape[0]
    t = t0 + h * np.arange(n)
    pad = REST_COMMANDS
    # the robot rests at the first command before the stream and at the
    # last one after it
    x = np.vstack([np.repeat(q[:1], pad, 0), q, np.repeat(q[-1:], pad, 0)])
    tx = t0 + h * (np.arange(x.shape[0]) - pad)
    ratio, when, value, limit = {}, {}, {}, {}

    def store(name, r, tt, v, lim):
        ratio[name], when[name], value[name], limit[name] = _worst(
            r, tt, v, lim)

    if limits.position is not None:
        r, side = _position_ratio(q, limits.position)
        store("position", r, t, q, side)
    v = np.diff(x, axis=0) / h            # step k-1 → k, at tx[1:]
    tv = tx[1:]
    lim_v = _velocity_limit(limits, x[:-1], x[1:], v)
    store("velocity", _ratio(v, lim_v), tv, v, lim_v)
    acc = np.diff(v, axis=0) / h
    ta = tx[1:-1]
    if limits.acceleration is not None:
        store("acceleration", _ratio(acc, limits.acceleration), ta, acc,
              limits.acceleration)
    if limits.jerk is not None:
        jerk = np.diff(acc, axis=0) / h
        store("jerk", _ratio(jerk, limits.jerk), tx[2:-1], jerk, limits.jerk)
    if limits.torque is not None or limits.torque_rate is not None:
        tt, tau = stream_torques(q, period=h, plant=plant, t0=t0)
        if limits.torque is not None:
            store("torque", _ratio(tau, limits.torque), tt, tau,
                  limits.torque)
        if limits.torque_rate is not None:
            rate = np.diff(tau, axis=0) / h
            store("torque_rate", _ratio(rate, limits.torque_rate), tt[1:],
                  rate, limits.torque_rate)
    if limits.contact_speed is not None and contacts:
        kinds = ("touchdown",) if limits.contact_limit_at == "touchdowns" \
            else ("touchdown", "liftoff")
        marked = [c for c in contacts if c.kind in kinds]
        if marked:
            speeds, times = _contact_speeds(plant, q, t, h, marked)
            r = _ratio(speeds, limits.contact_speed)
            ratio["contact_speed"], when["contact_speed"] = r, times
            value["contact_speed"] = speeds
            limit["contact_speed"] = np.full(r.shape, limits.contact_speed)
    return StreamCheck(ratio, when, value, limit, n, h)


def stream_torques(q, *, period: float = 0.001, plant=None,
                   t0: float = 0.0):
    """The joint torques (N·m) a position command stream ``q`` (N, 7) asks
    for, as ``check_command_stream`` forms them: Drake's inverse dynamics
    at each command with the central differences of the positions, the
    robot at rest before and after the stream. Returns (times (N + 2·rest,)
    s, torques (…, 7)); times are ``t0`` + k·period."""
    if plant is None:
        plant = robot.SharedFr3Plant(with_tool=True)
    h = float(period)
    pad = REST_COMMANDS
    x = np.vstack([np.repeat(q[:1], pad, 0), q, np.repeat(q[-1:], pad, 0)])
    tx = t0 + h * (np.arange(x.shape[0]) - pad)
    vc = (x[2:] - x[:-2]) / (2 * h)
    acc = (x[2:] - 2 * x[1:-1] + x[:-2]) / (h * h)
    return tx[1:-1], robot.inverse_dynamics(x[1:-1], vc, acc, plant=plant,
                                            damping=False)


def _contact_speeds(plant, q, t, h, contacts):
    """|nᵀ Δp|/h at each contact: the larger of the TCP steps into and out
    of the sample nearest to its time (m/s), and that sample's time."""
    context = plant.CreateDefaultContext()
    frame = robot.GetTcpFrame(plant)
    speeds, times = [], []
    for contact in contacts:
        k = int(np.clip(np.round((contact.time - t[0]) / h), 0,
                        q.shape[0] - 1))
        ks = np.arange(max(k - 1, 0), min(k + 1, q.shape[0] - 1) + 1)
        p = []
        for i in ks:
            plant.SetPositions(context, q[i])
            p.append(frame.CalcPoseInWorld(context).translation())
        steps = np.diff(np.array(p), axis=0) / h
        step = np.linalg.norm(steps, axis=1) if contact.normal is None \
            else steps @ contact.normal
        speeds.append(float(np.max(np.abs(step))) if step.size else 0.0)
        times.append(float(t[k]))
    return np.array(speeds), np.array(times)


def check_trajectory(trajectory, limits, *, plant=None,
                     contacts=()) -> StreamCheck:
    """check_command_stream of a ``plan.Trajectory`` sampled uniformly
    (its positions only; its own q̇, q̈ columns are not used)."""
    t = np.asarray(trajectory.t, dtype=float)
    steps = np.diff(t)
    if t.size < 2 or np.any(np.abs(steps - steps[0]) > 1e-9 * max(
            1.0, abs(t[-1]))):
        raise ValueError("trajectory: the samples must be uniform in time")
    return check_command_stream(trajectory.q, limits, period=float(steps[0]),
                                plant=plant, contacts=contacts, t0=float(t[0]))


def contacts_of(path, result) -> list:
    """The StreamContacts of a path's contacts under a TOPP result: each at
    the time the result reaches its s (the grid time where the contact is
    a grid point, else interpolated)."""
    return [StreamContact(float(np.interp(contact.s, result.s, result.t)),
                          contact.normal, contact.kind)
            for contact in path.contacts]


# The quantities a motion generator's commands are checked for, one command
# at a time (StreamChecker); the torques are the controller's business.
MOTION_QUANTITIES = ("position", "velocity", "acceleration", "jerk")


@dataclasses.dataclass(frozen=True)
class StreamViolation:
    """The first limit a command exceeds: ``quantity`` (one of
    MOTION_QUANTITIES), ``joint`` (1-based), ``ratio`` |value|/limit > 1,
    the ``value`` and the ``limit`` (units of ``UNITS[quantity]``)."""

    quantity: str
    joint: int
    ratio: float
    value: float
    limit: float


class StreamChecker:
    """``check_command_stream``, one command at a time: what a robot that
    receives the stream at 1 kHz can check (the simulated FR3 does, on
    every joint-position command).

    The same limits (a ``plan.TOPPLimits``) and the same arithmetic: the
    robot rests at ``q0`` (rad) before the first command; velocity,
    acceleration and jerk are backward differences at ``period`` s; the
    velocity limit is the position-dependent one at both ends of the step;
    every ratio |value|/limit must be ≤ 1 (no tolerance). The motion
    quantities only (MOTION_QUANTITIES): torques depend on the controller
    that follows the commands. ``worst`` holds the largest ratio per
    quantity and joint so far; pushing a stream and then ``finish()``
    gives the ratios of ``check_command_stream`` (tests compare them).
    """

    def __init__(self, limits, q0, *, period: float = 0.001):
        if not isinstance(limits, plan.TOPPLimits):
            raise ValueError(f"limits: expected a plan.TOPPLimits, got "
                             f"{type(limits).__name__}")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ValueError("q0: expected 7 finite joint positions (rad)")
        if not (robot.is_real(period) and np.isfinite(period) and period > 0):
            raise ValueError(f"period: must be a finite time > 0 s, got "
                             f"{period!r}")
        self.limits, self.period = limits, float(period)
        self._x = q0.copy()                 # the last command
        self._v = np.zeros(NUM_JOINTS)      # its velocity
        self._a = np.zeros(NUM_JOINTS)      # its acceleration
        self.worst = {name: np.zeros(NUM_JOINTS) for name in
                      MOTION_QUANTITIES if name in ("position", "velocity")
                      or getattr(limits, name) is not None}
        if limits.position is None:
            self.worst.pop("position")
        self.commands = 0

    @property
    def last(self) -> np.ndarray:
        """The last command (rad; a copy)."""
        return self._x.copy()

    def push(self, q) -> StreamViolation | None:
        """Checks the next command ``q`` (7, rad); returns the first limit
        it exceeds (position, velocity, acceleration, jerk, in this order;
        the worst joint), or None."""
        q = np.asarray(q, dtype=float)
        h = self.period
        v = (q - self._x) / h
        a = (v - self._v) / h
        found = None
        checks = []
        if "position" in self.worst:
            r, side = _position_ratio(q, self.limits.position)
            checks.append(("position", r, q, side))
        lim_v = _velocity_limit(self.limits, self._x, q, v)
        checks.append(("velocity", _ratio(v, lim_v), v, lim_v))
        if self.limits.acceleration is not None:
            checks.append(("acceleration",
                           _ratio(a, self.limits.acceleration), a,
                           self.limits.acceleration))
        if self.limits.jerk is not None:
            jerk = (a - self._a) / h
            checks.append(("jerk", _ratio(jerk, self.limits.jerk), jerk,
                           self.limits.jerk))
        for name, r, value, limit in checks:
            np.maximum(self.worst[name], r, out=self.worst[name])
            if found is None:
                i = int(np.argmax(r))
                if r[i] > 1.0:
                    found = StreamViolation(
                        name, i + 1, float(r[i]), float(value[i]),
                        float(np.broadcast_to(limit, r.shape)[i]))
        self._x, self._v, self._a = q.copy(), v, a
        self.commands += 1
        return found

    def finish(self) -> StreamViolation | None:
        """The robot comes to rest at the last command: pushes it
        REST_COMMANDS times (as ``check_command_stream`` pads the end);
        returns the first violation, or None."""
        found = None
        for _ in range(REST_COMMANDS):
            violation = self.push(self._x)
            found = found or violation
        return found
