"""The sweep of the safe-stop law's parameters: its grid (flags, JSON
file), a small sweep and its files, and a cell that is the campaign's
default law giving the campaign's trial results."""

import csv
import dataclasses
import json

import pytest

from kinteach_drake.experiments import safety, sweep


def test_the_grid_takes_the_defaults_for_the_axes_it_leaves_out(tmp_path):
    path = tmp_path / "grid.json"
    path.write_text(json.dumps({"profile": ["h3", "h5"],
                                "additions": [True, False]}))
    grid = sweep.load_grid(path)
    assert grid["profile"] == ("h3", "h5")
    assert grid["p_ths"] == safety.P_THS
    assert grid["v_ths"] == (safety.V_THS,)
    cells = sweep.grid_cells(grid)
    assert len(cells) == 2 * len(safety.P_THS) * 2
    # The profile varies slowest, additions fastest.
    assert cells[0] == sweep.Cell("h3", 0.05, -0.002, "constrained", True)
    assert cells[1] == sweep.Cell("h3", 0.05, -0.002, "constrained", False)
    assert cells[-1].profile == "h5"
    with pytest.raises(ValueError, match=r"grid\.json: p_ths: each value"):
        path.write_text(json.dumps({"p_ths": [0.1, -1]}))
        sweep.load_grid(path)


def test_a_cell_of_the_default_law_repeats_the_campaign():
    """With a trial's own profile and p_ths, the sweep's default-law cell
    (inertia spelled out as "constrained") gives the campaign's result for
    the default law, bit for bit."""
    (trial,), _ = safety.draw_trials(1, seed=0)
    cell = sweep.Cell(trial.profile, trial.p_ths, safety.V_THS,
                      "constrained", True)
    assert sweep.sweep_trial(trial, cell) == safety.run_trial(
        trial, "state_dependent")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    lines = []
    summary = sweep.run_sweep(
        out, n=1, seed=0, grid={"profile": ["h5"], "p_ths": [0.1, 0.2]},
        progress=lambda done, total, row: lines.append((done, total, row)))
    return out, summary, lines


def test_a_small_sweep_writes_its_files(small):
    out, summary, lines = small
    assert [(d, t) for d, t, _ in lines] == [(1, 2), (2, 2)]
    assert (out / "sweep.png").stat().st_size > 10_000
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["cells"] == json.loads(json.dumps(summary["cells"]))
    assert [c["p_ths"] for c in summary["cells"]] == [0.1, 0.2]
    with open(out / "cells.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["p_ths"]) for r in rows] == [0.1, 0.2]
    assert summary["failed"] == 0
    journal = (out / "trials.jsonl").read_text().splitlines()
    assert len(journal) == 1 + 2


def test_each_cell_counts_what_its_trials_gave(small):
    _, summary, lines = small
    for cell, (_, _, row) in zip(summary["cells"], lines):
        cell_of = sweep.Cell(*(cell[a] for a in sweep.AXES))
        assert row["approach_speed"] > 0 and row["horizon"] >= 8.0
        within = row["reachable"] and not safety.is_limited(row)
        assert cell["trials"] == int(row["reachable"])
        assert cell["within_limits"] == int(within)
        assert cell["safe_fraction"] == (float(row["safe"]) if within
                                         else None)
        assert cell["worst_touchdown_speed_all_trials"] == (
            row["touchdown_speed"] if row["reachable"] else None)
        assert dataclasses.asdict(cell_of)["p_ths"] == cell["p_ths"]


def test_resume_through_the_command_line(small, tmp_path,
                                         run_kinteach_in_process):
    """An interrupted sweep (its journal cut after the first trial, the
    second line torn) finishes with --resume: the same cells as a whole
    run, and only the missing trial is run again."""
    out, summary, _ = small
    folder = tmp_path / "run"
    folder.mkdir()
    header, first, second = (out / "trials.jsonl").read_text().splitlines()
    (folder / "trials.jsonl").write_text(f"{header}\n{first}\n{second[:40]}")
    code, _, stderr = run_kinteach_in_process(
        "experiment", "sweep", "--out", str(folder), "--profile", "h5",
        "--p-ths", "0.1", "0.2", "--n", "1", "--resume")
    assert code == 0, stderr
    assert stderr.count("] ") == 1 and "[2/2, " in stderr
    resumed = json.loads((folder / "summary.json").read_text())
    assert resumed["cells"] == json.loads(json.dumps(summary["cells"]))
    lines = (folder / "trials.jsonl").read_text().splitlines()
    assert lines[:2] == [header, first] and len(lines) == 3
