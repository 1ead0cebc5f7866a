"""A short Experiment A (one v0, two laws) and its files; the full run is
`kinteach experiment free-motion` (see README)."""

import json

import pytest

from kinteach_drake.experiments import free_motion
from kinteach_drake.experiments.free_motion import Method


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("free_motion")
    methods = (Method("free"),
               Method("state_dependent", profile="h5", inertia="constrained"))
    summary = free_motion.run_free_motion(out, v0s=(0.5,), methods=methods)
    return out, summary


def test_files_are_written(summary):
    out, result = summary
    assert (out / "fig4.png").stat().st_size > 10_000
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["setup"]["p_ths"] == 0.2
    assert len(on_disk["runs"]) == len(result["runs"]) == 2


def test_free_motion_hits_fast_and_the_law_touches_down_at_v_ths(summary):
    _, result = summary
    free, ours = result["runs"]
    v_ths = abs(result["setup"]["v_ths"])
    assert free["touchdown_speed"] > 0.2  # a large fraction of 0.5 m/s
    assert ours["touchdown_speed"] is not None
    assert ours["touchdown_speed"] <= 3 * v_ths
    assert ours["f_imp_max"] > 0 and free["f_imp_max"] == 0
    # The smooth profile gives no jump in f_IMP and a torque rate within
    # the FR3's 1000 N·m/s.
    assert ours["f_imp_max_jump"] < 0.1
    assert ours["tau_rate_max"] < 1000


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="v0"):
        free_motion.run_free_motion(tmp_path, v0s=(-0.1,))
    with pytest.raises(ValueError, match="jobs"):
        free_motion.run_free_motion(tmp_path, v0s=(0.1,), jobs=0)


@pytest.mark.slow
def test_full_experiment_a_reproduces_the_readme_claims(tmp_path):
    """The whole Experiment A (every law at every v0, as `kinteach
    experiment free-motion` runs it; minutes): the state-dependent law with
    the constrained inertia touches down at ≤ 1.1·|v_ths| or stops short,
    within 5 mm (the README reports ≤ 2.1 mm), for every profile and
    speed; the smooth profiles keep the
    commanded torque rate below the FR3's 1000 N·m/s, constant damping does
    not; no constant d both lands softly at the fastest speed and comes
    within 5 cm at the slowest."""
    result = free_motion.run_free_motion(tmp_path, jobs=2)
    v_ths = abs(result["setup"]["v_ths"])
    runs = result["runs"]
    ours = [r for r in runs if r["method"] == "state_dependent"
            and r["inertia"] == "constrained"]
    assert len(ours) == 4 * len(result["setup"]["v0s"])
    for run in ours:
        if run["touchdown_speed"] is not None:
            assert run["touchdown_speed"] <= 1.1 * v_ths, run
        else:
            assert run["stop_gap"] <= 5e-3, run
    smooth = [r for r in runs if r["method"] == "state_dependent"]
    assert max(r["tau_rate_max"] for r in smooth) < 1000
    constant = [r for r in runs if r["method"] == "constant"]
    assert max(r["tau_rate_max"] for r in constant) > 1000
    fastest, slowest = max(result["setup"]["v0s"]), min(
        result["setup"]["v0s"])
    for d in {r["d"] for r in constant}:
        fast = next(r for r in constant if r["d"] == d and r["v0"] == fastest)
        slow = next(r for r in constant if r["d"] == d and r["v0"] == slowest)
        soft = fast["touchdown_speed"] is not None and \
            fast["touchdown_speed"] <= 3 * v_ths
        near = slow["touchdown_speed"] is not None or slow["stop_gap"] < 0.05
        assert not (soft and near), d
