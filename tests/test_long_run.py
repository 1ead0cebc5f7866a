"""The long-run experiment (experiments/long_run.py) on a short run: 32
simulated s (three wiping cycles), the same code and criteria as the
10-minute run; the criteria themselves on synthetic runs, which must pass
below their bounds and fail above them."""

import copy

import numpy as np
import pytest

from kinteach_drake.experiments import long_run

DURATION, CHUNK, WARMUP = 32.0, 4.0, 3
LOG_PERIOD = 0.001


@pytest.fixture(scope="module")
def run():
    return long_run.simulate_long_run(DURATION, chunk_s=CHUNK)


@pytest.fixture(scope="module")
def checks(run):
    return {c["name"]: c for c in long_run.evaluate(run,
                                                    warmup_chunks=WARMUP)}


# The teaching configuration holds the arm's self-motion with the default
# null-space stiffness (20 N·m/rad); with 0 it drifted ≈ 0.1 rad per cycle
# (benchmarks/RESULTS.md, long_run).
@pytest.mark.parametrize("name", list(long_run.CRITERIA))
def test_short_run_meets_the_criteria(checks, name):
    check = checks[name]
    assert check["passed"], (f"{name}: {check['value']} {check['unit']} "
                             f"> {check['bound']} ({check['detail']})")


def test_the_section_states_every_verdict(run, checks):
    text = "\n".join(long_run.run_markdown(run, list(checks.values()),
                                           "short run"))
    for name, check in checks.items():
        row = next(line for line in text.splitlines()
                   if line.startswith(f"| {name} |"))
        assert ("PASS" if check["passed"] else "**FAIL**") in row
    assert "Second half of the cycle starts" in text
    assert f"{len(run['cycles'])} completed cycles" in text


def test_cycles_are_sampled_once_each_at_the_approach(run):
    starts = run["starts"]
    assert [s["cycle"] for s in starts] == list(range(len(starts)))
    assert len(starts) >= 4  # cycles of ≈ 10.5 s in 32 s
    assert len(run["cycles"]) == len(starts) - 1
    for k, cycle in enumerate(run["cycles"]):
        assert cycle["start_s"] == starts[k]["t"]
        assert cycle["cycle_time_s"] == pytest.approx(
            starts[k + 1]["t"] - starts[k]["t"])
    # The hand heads for the script's start point; the TCP follows it to
    # within the hand's coupling (≈ F/K_h: a few mm).
    for s in starts:
        assert np.linalg.norm(s["p_WT"] - long_run.Setup().start) < 0.01


def test_energy_against_an_independent_sum_over_bodies(run):
    """E = ½ vᵀM(q)v + Σ_b m_b·(−g)·p_WBcm: the mass matrix and each body's
    mass and centre of mass, against Drake's CalcKineticEnergy and
    CalcPotentialEnergy used by the benchmark."""
    from pydrake.multibody.tree import BodyIndex

    from kinteach_drake import teach

    plant = teach.MakeTeachingDiagram(environment="pipe").plant
    context = plant.CreateDefaultContext()
    g = plant.gravity_field().gravity_vector()
    bodies = [plant.get_body(BodyIndex(i)) for i in range(1,
                                                          plant.num_bodies())]
    for s in run["starts"]:
        plant.SetPositions(context, s["q"])
        plant.SetVelocities(context, s["v"])
        kinetic = 0.5 * s["v"] @ plant.CalcMassMatrix(context) @ s["v"]
        potential = sum(
            -body.get_mass(context) * g @ plant.EvalBodyPoseInWorld(
                context, body).multiply(body.CalcCenterOfMassInBodyFrame(
                    context)) for body in bodies)
        assert s["kinetic_J"] == pytest.approx(kinetic, rel=1e-9, abs=1e-12)
        assert s["potential_J"] == pytest.approx(potential, rel=1e-9)


def test_drained_logs_give_the_same_cycles_as_one_undrained_chunk(run):
    """The first cycle spans three 4 s chunks of the run (drain, carry);
    here it is simulated in one chunk with every sample kept."""
    whole = long_run.simulate_long_run(11.0, chunk_s=11.0)
    assert whole["chunks"][0]["held_samples"] == round(11.0 / LOG_PERIOD) + 1
    assert len(whole["cycles"]) == 1
    for a, b in zip(whole["starts"], run["starts"][:2]):
        for key in ("t", "q", "v", "p_WT", "kinetic_J", "potential_J"):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=0)
    assert whole["cycles"][0].keys() == run["cycles"][0].keys()
    for key, value in whole["cycles"][0].items():
        assert value == pytest.approx(run["cycles"][0][key], rel=1e-12), key


def test_logs_held_are_bounded_by_a_chunk_and_a_cycle(run):
    longest = max(c["cycle_time_s"] for c in run["cycles"])
    bound = round((CHUNK + longest) / LOG_PERIOD) + 1
    held = [c["held_samples"] for c in run["chunks"]]
    assert max(held) <= bound
    assert min(held) >= round(CHUNK / LOG_PERIOD)
    # Without draining, 32 s of logs would be held at the end.
    assert held[-1] < DURATION / LOG_PERIOD / 2


# -- the criteria on synthetic runs -----------------------------------------

BOUNDS = {"tcp_range_m": 0.002, "joint_range_rad": 0.01,
          "energy_growth_J": 0.3, "peak_torque_growth_Nm": 1.0,
          "touchdown_speed_growth_mps": 0.002, "rss_growth_mib": 10.0,
          "log_rate_bytes_per_s": 5e5, "sigma_min_Jv_m": 0.3,
          "mass_kg": 15.0, "tremor_m": 0.0005}
N, PERIOD = 21, 10.0  # cycle starts, s between them


def synthetic_run(**steps):
    """A steady run (cycle 0 different, as it starts at rest) with a linear
    change per cycle of the quantities named in ``steps``."""
    q0, p0 = np.linspace(-1.0, 1.0, 7), np.array([0.5, -0.2, 0.42])
    starts, cycles, chunks = [], [], []
    for k in range(N):
        starts.append({
            "t": k * PERIOD, "cycle": k,
            "q": q0 + (0.3 if k == 0 else 0.0)
            + k * np.eye(7)[2] * steps.get("joint", 0.0),
            "v": np.zeros(7),
            "p_WT": p0 + (0.01 if k == 0 else 0.0)
            + k * np.array([0.0, 1.0, 0.0]) * steps.get("tcp", 0.0),
            "R_WT": np.eye(3), "kinetic_J": 0.0 if k == 0 else 0.01,
            "potential_J": 80.0 + k * steps.get("energy", 0.0)})
    for k in range(N - 1):
        cycles.append({"start_s": k * PERIOD, "cycle_time_s": PERIOD,
                       "touchdowns": 0 if k == steps.get("miss") else 1,
                       "peak_torque_Nm": 44.0 + k * steps.get("torque", 0.0),
                       "touchdown_speed_mps": 0.017
                       + k * steps.get("speed", 0.0)})
    for k in range(N * 2):
        chunks.append({"t": (k + 1) * PERIOD / 2, "rss_mib":
                       (150.0 if k == 0 else 200.0)
                       + k * steps.get("rss", 0.0)})
    return {"starts": starts, "cycles": cycles, "chunks": chunks,
            "bounds": dict(BOUNDS), "rss_before_mib": 140.0,
            "null_vector": np.eye(7)[2]}


def _verdicts(run):
    return {c["name"]: c["passed"] for c in long_run.evaluate(
        run, warmup_chunks=WARMUP)}


def test_a_steady_run_passes_every_criterion():
    assert all(_verdicts(synthetic_run()).values())


# The step per cycle that makes each criterion's value equal its bound:
# ranges and trends over the N − 1 repeated cycle starts (N − 2 steps), the
# per-cycle trends over N − 2 repeated cycles (N − 3 steps), and memory:
# peak of the second half minus peak of the first half of the chunks after
# the warm-up.
_AFTER = 2 * N - WARMUP
STEP_AT_BOUND = {
    "tcp_drift": ("tcp", BOUNDS["tcp_range_m"] / (N - 2)),
    "posture_drift": ("joint", BOUNDS["joint_range_rad"] / (N - 2)),
    "energy_growth": ("energy", BOUNDS["energy_growth_J"] / (N - 2)),
    "peak_torque_growth": ("torque",
                           BOUNDS["peak_torque_growth_Nm"] / (N - 3)),
    "touchdown_speed_growth": ("speed",
                               BOUNDS["touchdown_speed_growth_mps"]
                               / (N - 3)),
    "memory_growth": ("rss", BOUNDS["rss_growth_mib"]
                      / (_AFTER - _AFTER // 2)),
}


@pytest.mark.parametrize("name", sorted(STEP_AT_BOUND))
@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_each_criterion_fails_just_above_its_bound(name, factor):
    key, step = STEP_AT_BOUND[name]
    verdicts = _verdicts(synthetic_run(**{key: factor * step}))
    assert verdicts[name] == (factor < 1)
    assert all(v for other, v in verdicts.items() if other != name)


def test_a_decrease_is_not_growth():
    verdicts = _verdicts(synthetic_run(energy=-1.0, torque=-1.0,
                                       speed=-0.001, rss=-1.0))
    assert all(verdicts.values())


def test_a_cycle_without_touch_down_fails():
    verdicts = _verdicts(synthetic_run(miss=5))
    assert not verdicts["touchdowns"]
    assert sum(not v for v in verdicts.values()) == 1


def test_too_few_samples_fail_rather_than_pass():
    run = synthetic_run()
    short = copy.deepcopy(run)
    short["starts"], short["cycles"] = run["starts"][:2], run["cycles"][:1]
    short["chunks"] = run["chunks"][:WARMUP + 1]
    verdicts = _verdicts(short)
    assert not any(verdicts[name] for name in (
        "tcp_drift", "posture_drift", "energy_growth", "peak_torque_growth",
        "touchdown_speed_growth", "memory_growth"))


@pytest.mark.parametrize("kwargs, name", [
    ({"duration_s": 0.0}, "duration_s"),
    ({"duration_s": float("nan")}, "duration_s"),
    ({"chunk_s": -1.0}, "chunk_s"),
    ({"null_space_stiffness": -1.0}, "null_space_stiffness"),
    ({"participant": "someone"}, "participant"),
])
def test_bad_arguments(kwargs, name):
    kwargs = {"duration_s": 1.0, **kwargs}
    with pytest.raises(ValueError, match=name):
        long_run.simulate_long_run(**kwargs)


def test_bad_warmup():
    with pytest.raises(ValueError, match="warmup_chunks"):
        long_run.evaluate(synthetic_run(), warmup_chunks=-1)


def test_linear_change_against_a_closed_form():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    assert long_run.linear_change(t, 3.0 * t - 1.0) == pytest.approx(12.0)
    assert np.isnan(long_run.linear_change([1.0], [2.0]))
