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


def test_scene_trials_are_seeded_and_leave_the_plane_trials_alone():
    """The scene trials come from a stream of their own: the plane trials
    of a seed are the same with or without them, the kinds take turns and
    each case is rebuilt from its recipe alone."""
    from kinteach_drake.experiments import surfaces

    first = safety.draw_scene_trials(6, seed=2)
    assert first == safety.draw_scene_trials(6, seed=2)
    assert first != safety.draw_scene_trials(6, seed=3)
    assert [t["kind"] for t in first] == list(safety.SCENE_KINDS) + [
        safety.SCENE_KINDS[0]]
    for trial in first:
        assert safety.SCENE_SPEEDS[0] <= trial["speed"] <= \
            safety.SCENE_SPEEDS[1]
        assert surfaces.rebuild(trial["recipe"]).name == trial["case"]
    with pytest.raises(ValueError, match="^scenes"):
        safety.run_safety("unused", n=1, scenes=-1)


def test_a_campaign_with_scene_trials(tmp_path):
    """One plane trial with one law and two scene trials (a sphere and the
    pipe's cylinder) with the default law: the scene rows are measured on
    the true geometry, summarized per kind, and drawn."""
    summary = safety.run_safety(tmp_path, n=1, seed=5, scenes=2,
                                laws=("state_dependent",))
    scene = summary["scene"]
    assert scene["all"]["trials"] == 2
    assert scene["sphere"]["trials"] == 1 and scene["cylinder"]["trials"] == 1
    rows = json.loads((tmp_path / "trials.json").read_text())
    scene_rows = [r for r in rows if r.get("scene")]
    assert len(scene_rows) == 2 and len(rows) == 3
    for row in scene_rows:
        # Safe, as for the planes: no touch-down faster than 3·|v_ths|.
        if row["touchdown_speed"] is not None:
            assert row["safe"] == (row["touchdown_speed"]
                                   <= 3 * abs(safety.V_THS))
        else:
            assert row["safe"] and row["stopped_short"] or row["timed_out"]
        assert row["safe_within_5mm"] == (
            (row["touchdown_speed"] is not None and row["safe"])
            or (row["stopped_short"] and row["stop_gap"] <= 5e-3))
        assert row["zeta_min"] >= -1e-3
    assert scene["all"]["safe_fraction"] == 1.0
    assert (tmp_path / "scenes.png").stat().st_size > 5000
