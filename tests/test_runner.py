"""The trial runner on every executor: in this process, on local processes
and on a real ``distributed.LocalCluster`` of 2 worker processes on
127.0.0.1 (no mock): the same results in the same order, a killed worker's
trials re-run once, errors recorded, ``--resume`` after an interruption,
an unreachable scheduler reported at once. Everything talks to 127.0.0.1
only."""

import json
import os
import pathlib
import signal
import socket
import threading
import time

import distributed
import numpy as np
import psutil
import pytest
import runner_tasks

from kinteach_drake.experiments import runner, safety, sweep
from kinteach_drake.experiments.runner import Runner, Task


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_within_10_s(
        tmp_path, run_kinteach_in_process):
    before = _children()
    address = f"tcp://127.0.0.1:{_closed_port()}"
    started = time.monotonic()
    code, stdout, stderr = run_kinteach_in_process(
        "experiment", "sweep", "--out", str(tmp_path / "run"), "--n", "1",
        "--executor", "dask", "--scheduler", address)
    assert time.monotonic() - started < 10
    assert code == 2 and stdout == ""
    (line,) = stderr.strip().splitlines()
    assert line.startswith(f"kinteach: error: --scheduler: nothing listens "
                           f"at {address} (connection refused)"), line
    assert not (tmp_path / "run").exists()
    assert _children() <= before


@pytest.fixture(scope="module")
def cluster():
    """One LocalCluster for the module (2 worker processes, one thread
    each, loopback), configured as the runner's own: a trial whose worker
    is lost is run once more. Closed, it leaves no process behind, the
    workers the tests killed and their replacements included."""
    before = _children()
    with runner.start_local_cluster(2) as local:
        yield local
    deadline = time.monotonic() + 10
    while _children() - before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _children() <= before


@pytest.fixture(scope="module")
def campaign():
    """Four of the safe-stop campaign's trials (seed 0) with free motion,
    the quick law: real simulations, half a second or so each."""
    trials, _ = safety.draw_trials(4, seed=0)
    return safety.campaign_tasks(trials, ("free",), seed=0)


def _results(outcomes):
    return [(o.key, o.result, o.error) for o in outcomes]


def _children() -> set:
    """The pids of this process's live descendants, but multiprocessing's
    resource tracker (started once, on first use, for the whole run)."""
    alive = set()
    for child in psutil.Process().children(recursive=True):
        try:
            if child.status() != psutil.STATUS_ZOMBIE and \
                    "resource_tracker" not in " ".join(child.cmdline()):
                alive.add(child.pid)
        except psutil.NoSuchProcess:
            pass
    return alive


@pytest.fixture(scope="module")
def inline_results(campaign):
    with Runner() as pool:
        return pool.run(campaign)


def test_dask_gives_the_results_of_this_process_in_the_same_order(
        campaign, inline_results, cluster):
    assert all(o.ok for o in inline_results)
    with Runner("dask", scheduler=cluster.scheduler_address) as pool:
        on_dask = pool.run(campaign)
    assert _results(on_dask) == _results(inline_results)
    # Both workers took part, and each built its diagram (one law) once
    # and reused it for its next trials (a new context per trial).
    assert len({o.meta["worker"] for o in on_dask}) == 2
    assert sum(o.meta["build_s"] > 0 for o in inline_results) == 1
    assert sum(o.meta["build_s"] > 0 for o in on_dask) == 2


@pytest.mark.slow
def test_local_processes_give_the_results_of_this_process(campaign,
                                                          inline_results):
    with Runner("local", jobs=2) as pool:
        on_processes = pool.run(campaign)
    assert _results(on_processes) == _results(inline_results)
    assert sum(o.meta["build_s"] > 0 for o in on_processes) == 2


@pytest.mark.parametrize("jobs", [2, 3])
def test_every_executor_and_worker_count_keeps_the_order(jobs, cluster):
    values = np.random.default_rng(jobs).standard_normal(12).tolist()
    tasks = [Task(f"t{i}", runner_tasks.square, (v,)) for i, v in
             enumerate(values)]
    expected = [runner_tasks.square(v) for v in values]
    with Runner("local", jobs=jobs) as pool:
        assert [o.result for o in pool.run(tasks)] == expected
    with Runner("dask", scheduler=cluster.scheduler_address) as pool:
        assert [o.result for o in pool.run(tasks)] == expected


@pytest.mark.parametrize("executor", ["dask", "local"])
def test_a_killed_worker_is_replaced_and_its_trial_run_again(
        executor, cluster, tmp_path):
    tasks = [Task(f"t{x}", runner_tasks.slow_square, (x, 0.6, tmp_path),
                  {"x": x}) for x in range(4)]
    killed = []

    def kill_the_first_started():
        deadline = time.monotonic() + 20
        while not killed and time.monotonic() < deadline:
            marks = sorted(tmp_path.glob("*.*"))
            if marks:
                x, pid = marks[0].name.split(".")
                os.kill(int(pid), signal.SIGKILL)
                killed.append((x, int(pid)))
            time.sleep(0.05)

    scheduler = cluster.scheduler_address if executor == "dask" else None
    before = _children()
    started = time.monotonic()
    with Runner(executor, jobs=2, scheduler=scheduler) as pool:
        watcher = threading.Thread(target=kill_the_first_started)
        watcher.start()
        outcomes = pool.run(tasks)
        watcher.join()
    assert time.monotonic() - started < 30
    assert [o.result for o in outcomes] == [runner_tasks.square(x)
                                            for x in range(4)]
    (x, pid), = killed
    starts = sorted(p.name for p in tmp_path.glob(f"{x}.*"))
    assert len(starts) == 2 and f"{x}.{pid}" in starts  # run again elsewhere
    assert outcomes[int(x)].meta["worker"].split(":")[1] != str(pid)
    assert not psutil.pid_exists(pid) or \
        psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    if executor == "local":
        assert _children() <= before  # the pools are gone
    else:  # the nanny replaces the worker: the cluster has 2 again
        with distributed.Client(cluster) as client:
            client.wait_for_workers(2, timeout=20)


@pytest.mark.parametrize("executor", ["dask", "local"])
def test_a_trial_that_kills_its_worker_twice_is_recorded_and_the_run_goes_on(
        executor, cluster, tmp_path):
    tasks = [Task("good 2", runner_tasks.square, (2,), {"x": 2}),
             Task("crash", runner_tasks.kill_worker, (9, tmp_path),
                  {"x": 9, "seed": 4}),
             Task("good 3", runner_tasks.square, (3,), {"x": 3})]
    scheduler = cluster.scheduler_address if executor == "dask" else None
    with Runner(executor, jobs=2, scheduler=scheduler) as pool:
        outcomes = pool.run(tasks, journal=tmp_path / "trials.jsonl")
    good2, crash, good3 = outcomes
    assert good2.result == runner_tasks.square(2)
    assert good3.result == runner_tasks.square(3)
    assert crash.error.startswith("WorkerLost:")
    assert crash.params == {"x": 9, "seed": 4}
    assert len(list(tmp_path.glob("9.*"))) == 2  # run once more, not again
    lines = (tmp_path / "trials.jsonl").read_text().splitlines()
    records = {r["key"]: r for r in map(json.loads, lines[1:])}
    assert records["crash"]["error"] == crash.error
    assert records["crash"]["params"] == {"x": 9, "seed": 4}


def test_a_failing_trial_is_recorded_with_its_parameters(cluster, tmp_path):
    tasks = [Task(f"t{x}", runner_tasks.fail_for, (x, 2), {"x": x, "seed": 7})
             for x in range(4)]
    with Runner("dask", scheduler=cluster.scheduler_address) as pool:
        on_dask = pool.run(tasks, journal=tmp_path / "trials.jsonl")
    with Runner() as pool:
        inline = pool.run(tasks)
    assert _results(on_dask) == _results(inline)
    failed = on_dask[2]
    assert not failed.ok and failed.error == "ValueError: x: 2 is the bad one"
    assert "runner_tasks.py" in failed.traceback
    assert runner.failure_rows(on_dask) == [
        {"key": "t2", "params": {"x": 2, "seed": 7},
         "error": "ValueError: x: 2 is the bad one"}]


def test_an_experiment_counts_its_failed_trials(tmp_path, monkeypatch):
    real = safety.run_trial

    def failing(trial, law, **kwargs):
        if trial.index == 1:
            raise RuntimeError("simulated failure")
        return real(trial, law, **kwargs)

    monkeypatch.setattr(safety, "run_trial", failing)
    summary = safety.run_safety(tmp_path, n=2, seed=0, laws=("free",))
    assert summary["failed"] == 1
    (failed,) = summary["failed_trials"]
    assert failed["key"] == "1/free"
    assert failed["error"] == "RuntimeError: simulated failure"
    assert failed["params"]["seed"] == 0
    assert failed["params"]["trial"]["index"] == 1
    rows = json.loads((tmp_path / "trials.json").read_text())
    assert [r["trial"]["index"] for r in rows] == [0]
    assert summary["free"]["all"]["trials"] == 1


def test_resume_continues_an_interrupted_campaign(campaign, inline_results,
                                                  tmp_path):
    journal = tmp_path / "trials.jsonl"

    def interrupt(done, total, outcome):
        if done == 2:
            raise KeyboardInterrupt

    with Runner() as pool, pytest.raises(KeyboardInterrupt):
        pool.run(campaign, journal=journal, experiment="safety",
                 campaign={"n": 4}, progress=interrupt)
    # A crash in the middle of writing the next line leaves it torn.
    with open(journal, "a") as handle:
        handle.write('{"key": "2/free", "params": {"se')
    ran = []
    with Runner() as pool:
        resumed = pool.run(campaign, journal=journal, experiment="safety",
                           campaign={"n": 4}, resume=True,
                           progress=lambda d, t, o: ran.append((d, o.key)))
    assert _results(resumed) == _results(inline_results)
    keys = [t.key for t in campaign]
    assert ran == [(d + 1, key) for d, key in enumerate(keys)][2:]
    lines = journal.read_text().splitlines()
    assert len(lines) == 1 + len(campaign)  # the torn line is gone
    header, records = runner.read_journal(journal)
    assert header["total"] == len(campaign) and set(records) == set(keys)
    with Runner() as pool, pytest.raises(ValueError,
                                         match="^resume: .* another campaign"):
        pool.run(campaign, journal=journal, experiment="safety",
                 campaign={"n": 5}, resume=True)


def _sweep_on_dask(tmp_path, run_kinteach_in_process, *executor):
    """``kinteach experiment sweep`` of one cell × 2 trials with
    ``executor`` flags, and the same sweep in this process."""
    args = ["--profile", "h5", "--p-ths", "0.1", "--n", "2"]
    code, stdout, stderr = run_kinteach_in_process(
        "experiment", "sweep", "--out", str(tmp_path / "dask"), *args,
        "--executor", "dask", *executor)
    assert code == 0, stderr
    here = sweep.run_sweep(tmp_path / "here", n=2,
                           grid={"profile": ["h5"], "p_ths": [0.1]})
    there = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert there["cells"] == json.loads(json.dumps(here["cells"]))
    assert there["cells"][0]["trials"] == 2
    # Each trial streamed as one line, after the header.
    lines = (tmp_path / "dask" / "trials.jsonl").read_text().splitlines()
    assert len(lines) == 3
    assert "[2/2, " in stderr and "ETA" in stderr


def test_the_sweep_on_a_running_scheduler_equals_the_sweep_in_process(
        cluster, tmp_path, run_kinteach_in_process):
    _sweep_on_dask(tmp_path, run_kinteach_in_process, "--scheduler",
                   cluster.scheduler_address)


@pytest.mark.slow
def test_the_sweep_on_its_own_local_cluster_equals_the_sweep_in_process(
        tmp_path, run_kinteach_in_process):
    before = _children()
    _sweep_on_dask(tmp_path, run_kinteach_in_process, "--jobs", "2")
    assert _children() <= before  # the cluster it started is gone


def test_progress_line_rate_and_eta():
    clock = iter([0.0, 20.0, 40.0]).__next__
    lines = []

    class Stream:
        def write(self, text):
            lines.append(text)

        def flush(self):
            pass

    line = runner.ProgressLine(Stream(), clock=clock)
    line(300, 1000, "first after a resume")
    line(301, 1000, "b")
    line(302, 1000, "c")
    text = "".join(lines).splitlines()
    assert text[0] == "[300/1000, — trials/s, ETA —] first after a resume"
    assert text[1] == "[301/1000, 3.00 trials/min, ETA 3 h 53 min] b"
    assert text[2] == "[302/1000, 3.00 trials/min, ETA 3 h 52 min] c"


def _nothing_may_run(done, total, outcome):
    raise AssertionError(f"{outcome.key} ran again")


def test_journal_floats_come_back_exactly(tmp_path):
    values = np.random.default_rng(1).standard_normal(50).tolist()
    tasks = [Task(f"t{i}", runner_tasks.square, (v,)) for i, v in
             enumerate(values)]
    with Runner() as pool:
        fresh = pool.run(tasks, journal=tmp_path / "trials.jsonl")
    with Runner() as pool:
        resumed = pool.run(tasks, journal=tmp_path / "trials.jsonl",
                           resume=True, progress=_nothing_may_run)
    assert [o.result for o in resumed] == [o.result for o in fresh]
    assert [o.result["square"] for o in fresh] == [v * v for v in values]
    assert fresh[0].result["inf"] == float("inf")


def test_bad_journal_lines_are_refused(tmp_path):
    path = pathlib.Path(tmp_path, "trials.jsonl")
    path.write_text("not a header\n")
    with pytest.raises(ValueError, match="not a trial journal"):
        runner.read_journal(path)
    header = json.dumps({"format": runner.JOURNAL_FORMAT})
    path.write_text(header + "\n[1, 2]\n" + '{"key": "a"}\n')
    with pytest.raises(ValueError, match="line 2: not a trial record"):
        runner.read_journal(path)
