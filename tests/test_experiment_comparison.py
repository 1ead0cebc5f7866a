"""A one-participant, one-cycle method comparison through the CLI (two
processes) and its files; the full study is `kinteach experiment
comparison` (benchmarks/comparison.py)."""

import contextlib
import dataclasses
import io
import json

import pytest

from kinteach_drake import cli
from kinteach_drake.experiments import comparison
from kinteach_drake.teach import study_participants

REGISTRATION = {"comparison": ("kinteach_drake.experiments.comparison",
                               "method comparison (Table I)")}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("comparison")
    stderr = io.StringIO()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cli, "EXPERIMENTS", {**cli.EXPERIMENTS, **REGISTRATION})
        with contextlib.redirect_stderr(stderr):
            # Seed 3's participant has a short cycle (≈ 8 s): a quick test.
            code = cli.main(["experiment", "comparison", "--out", str(out),
                             "--participants", "1", "--cycles", "1",
                             "--seed", "3", "--jobs", "2"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    return out, summary, stderr.getvalue()


def test_files_and_progress(study):
    out, summary, stderr = study
    assert (out / "comparison.png").stat().st_size > 10_000
    table = (out / "table1.md").read_text()
    for method, paper in comparison.PAPER.items():
        assert method.replace("_", " ") in table
        assert f"{paper['force_N']:.1f}" in table
        assert f"{paper['energy_J']:.1f}" in table
    # One progress line per trial, while it runs.
    assert stderr.count("] participant 0 ") == 4
    assert summary["setup"]["p_ths"] == 0.15
    assert summary["participants"] == [
        dataclasses.asdict(study_participants(1, seed=3)[0])]
    assert summary["setup"]["torque_rate_limit"] == 1000.0


def test_every_trial_completes_with_one_touchdown_per_cycle(study):
    _, summary, _ = study
    trials = summary["trials"]
    assert sorted(row["method"] for row in trials) == sorted(
        comparison.MODES)
    for row in trials:
        assert row["completed"]
        (cycle,) = row["cycles"]
        assert cycle["touchdown_s"] is not None
        assert cycle["energy_J"] >= 0
        assert 0 < cycle["cycle_time_s"] <= row["simulated_s"]
    for method, medians in summary["medians"].items():
        for name in ("force_N", "energy_J", "touchdown_speed_mps"):
            assert medians[name] is not None, (method, name)


def test_damping_slows_the_touchdown(study):
    _, summary, _ = study
    m = summary["medians"]
    gc, cd, sd = (m[k] for k in ("gravity_compensation",
                                 "constant_damping", "state_dependent"))
    # The state-dependent law brakes the approach near the pipe; gravity
    # compensation lets the hand's fast approach hit it.
    assert gc["touchdown_speed_mps"] > 5 * sd["touchdown_speed_mps"]
    assert gc["touchdown_speed_mps"] > cd["touchdown_speed_mps"]
    assert gc["force_raw_N"] > sd["force_raw_N"]
    assert gc["force_N"] > sd["force_N"]


@pytest.mark.parametrize("argv, name", [
    (["--participants", "0"], "--participants"),
    (["--cycles", "0"], "--cycles"),
    (["--jobs", "0"], "--jobs"),
    (["--seed", "-1"], "--seed"),
])
def test_cli_rejects_bad_arguments(monkeypatch, capsys, tmp_path, argv,
                                   name):
    monkeypatch.setattr(cli, "EXPERIMENTS",
                        {**cli.EXPERIMENTS, **REGISTRATION})
    code = cli.main(["experiment", "comparison", "--out", str(tmp_path),
                     *argv])
    assert code == 2
    assert name in capsys.readouterr().err


@pytest.mark.parametrize("kwargs, name", [
    (dict(participants=0), "participants"),
    (dict(cycles=1.5), "cycles"),
    (dict(jobs=True), "jobs"),
    (dict(methods=("gravity_compensation", "teleport")), "methods"),
])
def test_run_comparison_rejects_bad_arguments(tmp_path, kwargs, name):
    with pytest.raises(ValueError, match=f"^{name}:"):
        comparison.run_comparison(tmp_path, **kwargs)
