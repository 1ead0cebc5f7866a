"""A few trials of the safe-stop campaign, with its files."""

import json

import numpy as np
import pytest

from kinteach_drake.experiments import safety


def test_trials_are_reproducible_and_inside_the_ranges():
    a = [safety.draw_trial(np.random.default_rng(3), i) for i in range(20)]
    b = [safety.draw_trial(np.random.default_rng(3), i) for i in range(20)]
    assert a == b
    for trial in a:
        n, d = np.array(trial.normal), np.array(trial.direction)
        assert abs(np.linalg.norm(n) - 1) < 1e-12
        assert np.degrees(np.arccos(-n @ d)) <= 60 + 1e-9
        assert 0.05 <= trial.speed <= 1.5 and trial.profile in safety.TRIAL_PROFILES
        if trial.surface_kind == "tilted":
            assert 30 - 1e-9 <= np.degrees(np.arccos(n[2])) <= 60 + 1e-9


def test_a_small_campaign_writes_its_files(tmp_path):
    summary = safety.run_safety(tmp_path, n=2, seed=5)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "touchdown.png").stat().st_size > 5000
    rows = json.loads((tmp_path / "trials.json").read_text())
    assert len(rows) == 2 * len(safety.LAWS)
    default = [r for r in rows if r["method"] == "state_dependent"]
    for row in default:
        if not safety.is_limited(row) and row["touchdown_speed_1d"] <= \
                3 * abs(safety.V_THS):
            assert row["safe"], row
    assert on_disk["n"] == 2 and "state_dependent_paper" in summary
    assert all(r["horizon"] >= safety.MIN_TRIAL_TIME for r in rows
               if r["reachable"])


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="^n"):
        safety.run_safety(tmp_path, n=0)
    with pytest.raises(ValueError, match="^push_max"):
        safety.run_safety(tmp_path, n=1, push_max=-1.0)


def test_limited_counts_effort_rate_and_joint_limits():
    base = {"saturated": False, "joint_limited": False,
            "peak_torque_rate": 640.0}
    assert not safety.is_limited(base)
    assert safety.is_limited({**base, "saturated": True})
    assert safety.is_limited({**base, "joint_limited": True})
    # A logged 1 ms step at the FR3's 1000 N·m/s: the limiter held it back.
    assert safety.is_limited({**base, "peak_torque_rate": 1000.0000000003})
    assert not safety.is_limited({**base, "peak_torque_rate": 998.0})
