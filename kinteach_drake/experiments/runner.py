"""One runner for every experiment's trials: in this process, on local
processes, or on a Dask cluster.

An experiment makes its trials (seeded parameters, in this process) as
:class:`Task` s — a module-level function and its picklable arguments —
and :class:`Runner` executes them:

- ``executor="local"``: in this process (``jobs=1``) or on ``jobs`` local
  processes (``concurrent.futures``, spawned);
- ``executor="dask"``: on a running Dask scheduler (``scheduler=
  "tcp://HOST:PORT"``), or on a ``distributed.LocalCluster`` of ``jobs``
  worker processes on 127.0.0.1 started for the run.

Results come back in the tasks' order, whatever the executor and the
number of workers; each passes through JSON (``json.dumps`` of Python,
which writes inf and NaN as ``Infinity``/``NaN``), so a result read back
from the journal equals a fresh one bit for bit. A worker builds what the
trials share (a diagram per law and configuration) once, through
:func:`cached`, and reuses it: a new context per trial, not a new diagram
(diagrams cannot be pickled, so they never travel).

With a journal (``DIR/trials.jsonl``) every finished trial is appended as
one JSON line as it ends; ``resume=True`` runs only the trials the journal
does not hold a result for (a torn last line, from a crash, is dropped). A
trial that raises is recorded with its parameters (seed included) and the
error, and the run goes on. A trial whose worker is lost is run once more
on another worker (Dask: the scheduler's ``allowed-failures``, set to 1 for
the clusters started here; local processes: a new pool); lost twice, it is
recorded as failed.

Worker processes are spawned: a script that runs trials on them must start
from ``if __name__ == "__main__":`` (they import its main module).
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import dataclasses
import json
import logging
import math
import multiprocessing
import os
import pathlib
import re
import socket
import sys
import threading
import time
import traceback
import uuid
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

from kinteach_drake.errors import as_option_error
from kinteach_drake.fileio import atomic_output, json_default

EXECUTORS = ("local", "dask")
JOURNAL_NAME = "trials.jsonl"
JOURNAL_FORMAT = "kinteach-trials/1"
SCHEDULER_TIMEOUT = 5.0  # s for a TCP connection to the scheduler
SCHEDULER_HANDSHAKE = 5.0  # s for the Dask scheduler to answer then
CACHE_SIZE = 16  # objects cached per worker thread (diagrams per law)
ALLOWED_WORKER_LOSSES = 1  # a trial is re-run once after its worker is lost
WINDOW_REFRESH = 2.0  # s between two questions for the cluster's size
_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):"
                      r"(\d{1,5})$")


@dataclasses.dataclass(frozen=True)
class Task:
    """One trial: ``function(*args)`` returns its result, a dict of
    JSON-serialisable values (numpy values and arrays allowed).

    Attributes:
        key: unique within a run (names the trial in the journal).
        function: a module-level function (it is pickled by reference to
            reach another process).
        args: its arguments (picklable; the trial's seeded parameters).
        params: what the journal records with the result or the error —
            JSON-serialisable, the seed included (for a resumed run it must
            equal the journal's).
    """

    key: str
    function: Callable
    args: tuple = ()
    params: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """A finished trial: its ``result`` (dict), or the ``error`` it raised
    (``"TypeName: message"``, with ``traceback``); ``meta`` says where and
    how long it ran (``worker`` host:pid, ``wall_s`` and ``build_s``: s, of
    which building cached objects), not part of the result."""

    key: str
    params: dict
    result: dict | None = None
    error: str | None = None
    traceback: str | None = None
    meta: dict = dataclasses.field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.error is None

    def record(self) -> dict:
        """The journal's line for this outcome (a dict)."""
        line = {"key": self.key, "params": self.params}
        if self.ok:
            line["result"] = self.result
        else:
            line["error"] = self.error
            line["traceback"] = self.traceback
        line["meta"] = self.meta
        return line


def failure_rows(outcomes) -> list:
    """The failed trials of ``outcomes`` as the summaries list them:
    [{"key", "params", "error"}, ...]."""
    return [{"key": o.key, "params": o.params, "error": o.error}
            for o in outcomes if not o.ok]


# -- what a worker keeps between trials ---------------------------------------

_LOCAL = threading.local()


def cached(key, build: Callable):
    """The object ``build()`` made for ``key`` in this worker thread, built
    on first use and kept for the next trials (at most CACHE_SIZE keys, the
    least recently used dropped): what a worker builds once per law and
    configuration, such as a diagram. ``key`` must be hashable and name
    everything ``build`` depends on. The objects are per thread, so a Dask
    worker with several threads never shares one between two running
    trials."""
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = collections.OrderedDict()
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    started = time.perf_counter()
    value = build()
    _LOCAL.build_s = getattr(_LOCAL, "build_s", 0.0) + (
        time.perf_counter() - started)
    while len(cache) >= CACHE_SIZE:
        cache.popitem(last=False)
    cache[key] = value
    return value


def clear_cache():
    """Drops what :func:`cached` keeps in this thread."""
    _LOCAL.cache = collections.OrderedDict()


def _execute(task: Task) -> dict:
    """Runs one task where it lands (any process): its result as JSON text,
    or the error it raised; with where and how long it ran."""
    _LOCAL.build_s = 0.0
    started = time.perf_counter()
    reply = {}
    try:
        result = task.function(*task.args)
        if not isinstance(result, dict):
            raise TypeError(f"a trial must return a dict, got "
                            f"{type(result).__name__}")
        reply["json"] = json.dumps(result, default=json_default)
    except Exception as error:  # recorded; the run goes on
        reply["error"] = _error_line(error)
        reply["traceback"] = traceback.format_exc()
    reply["meta"] = {"worker": f"{socket.gethostname()}:{os.getpid()}",
                     "wall_s": time.perf_counter() - started,
                     "build_s": _LOCAL.build_s}
    return reply


def _error_line(error: BaseException) -> str:
    message = str(error).strip().splitlines()
    return f"{type(error).__name__}: {message[0] if message else ''}".strip()


def _outcome(task: Task, reply: dict) -> Outcome:
    if "json" in reply:
        return Outcome(task.key, task.params, result=json.loads(reply["json"]),
                       meta=reply["meta"])
    return Outcome(task.key, task.params, error=reply["error"],
                   traceback=reply.get("traceback"),
                   meta=reply.get("meta", {}))


def _failed(task: Task, error: BaseException) -> Outcome:
    """The outcome of a task that failed outside its function (its
    arguments could not be sent, or its result not received)."""
    return Outcome(task.key, task.params, error=_error_line(error),
                   traceback="".join(traceback.format_exception(error)))


def _lost(task: Task, how: str) -> Outcome:
    return Outcome(task.key, task.params,
                   error=f"WorkerLost: {how} (a trial whose worker is lost "
                         f"is run {ALLOWED_WORKER_LOSSES} more time)")


# -- arguments ----------------------------------------------------------------

def check_executor(executor: str = "local", jobs: int = 1,
                   scheduler: str | None = None, *,
                   names=("executor", "jobs", "scheduler")) -> None:
    """ValueError (naming the argument, ``names``) unless ``executor`` is
    one of EXECUTORS, ``jobs`` a positive integer and ``scheduler`` None or
    a ``tcp://HOST:PORT`` address given with ``executor="dask"``."""
    if executor not in EXECUTORS:
        raise ValueError(f"{names[0]}: must be one of "
                         f"{', '.join(EXECUTORS)}, got {executor!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"{names[1]}: must be a positive integer, got "
                         f"{jobs!r}")
    if scheduler is None:
        return
    if executor != "dask":
        raise ValueError(f"{names[2]}: a scheduler address is for the Dask "
                         f"executor; add {_flag(names[0])} dask")
    match = _ADDRESS.match(scheduler) if isinstance(scheduler, str) else None
    if match is None or not 0 < int(match.group(3)) < 65536:
        raise ValueError(f"{names[2]}: expected a Dask scheduler address "
                         f"tcp://HOST:PORT, got {scheduler!r}")


def _flag(name: str) -> str:
    return name if name.startswith("--") else f"{name}="


def check_resume(out_dir, resume: bool, *, argument: str = "resume"
                 ) -> pathlib.Path:
    """The journal path ``out_dir/trials.jsonl``; with ``resume`` a
    ValueError (naming ``argument``) when there is none to resume."""
    path = pathlib.Path(out_dir) / JOURNAL_NAME
    if resume and not path.is_file():
        raise ValueError(f"{argument}: there is no {path} to resume; run "
                         "without it to start the campaign")
    return path


# -- the journal --------------------------------------------------------------

def read_journal(path) -> tuple[dict, dict]:
    """(header, {key: record}) of a journal; the last record of a key wins.
    A torn last line (no newline: the run was killed while writing it) is
    dropped, and cut from the file so that appending continues cleanly.
    ValueError for a file that is not a journal or is damaged elsewhere."""
    path = pathlib.Path(path)
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with open(path, "r+b") as handle:
            handle.truncate(end)
    lines = data[:end].split(b"\n")[:-1]
    try:
        header = json.loads(lines[0]) if lines else None
    except ValueError:
        header = None
    if not isinstance(header, dict) or header.get("format") != JOURNAL_FORMAT:
        raise ValueError(f"{path}: not a trial journal (its first line must "
                         f"be the {JOURNAL_FORMAT} header)")
    records = {}
    for number, line in enumerate(lines[1:], start=2):
        try:
            record = json.loads(line)
        except ValueError:
            record = None
        if not isinstance(record, dict) or "key" not in record:
            raise ValueError(f"{path}, line {number}: not a trial record")
        records[record["key"]] = record
    return header, records


def _normalized(value):
    """``value`` as it reads back from JSON (tuples become lists...)."""
    return json.loads(json.dumps(value, default=json_default))


class _Journal:
    """Appends one line per finished trial to ``path`` (flushed and synced
    at once, so a crash loses at most the line being written)."""

    def __init__(self, path, header: dict, resume: bool):
        self.path = pathlib.Path(path)
        self.done = {}
        if resume:
            old, records = read_journal(self.path)
            for name in ("experiment", "campaign"):
                if old.get(name) != header[name]:
                    raise ValueError(_differs(self.path, name, old.get(name),
                                              header[name]))
            self.done = records
        else:
            with atomic_output(self.path) as tmp:
                tmp.write_text(json.dumps(header) + "\n")
        self._handle = open(self.path, "a", encoding="utf-8")

    def write(self, outcome: Outcome):
        self._handle.write(json.dumps(outcome.record(), default=json_default)
                           + "\n")
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def close(self):
        self._handle.close()


def _differs(path, name, old, new) -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                return (f"resume: {path} is from another campaign ({key} "
                        f"{old.get(key)!r} there, {new.get(key)!r} now); use "
                        "the same options, or another output folder")
    return (f"resume: {path} is from another run ({name} {old!r} there, "
            f"{new!r} now); use another output folder")


def _connect(address: str, name: str):
    """A Dask client of the scheduler at ``address``; ValueError (naming
    ``name``) when nothing listens there (a TCP connection first, so that
    a refused one is reported at once) or what answers is no Dask
    scheduler (asked for its identity with a deadline: Dask's own
    handshake has none, distributed#8071)."""
    from distributed import Client

    _, host, port = _ADDRESS.match(address).groups()
    fix = ("start one (`dask scheduler`), or run without a scheduler "
           "address to start a local cluster")
    try:
        socket.create_connection((host.strip("[]"), int(port)),
                                 timeout=SCHEDULER_TIMEOUT).close()
    except OSError as error:
        reason = (error.strerror or str(error) or "timed out").lower()
        raise ValueError(f"{name}: nothing listens at {address} ({reason}); "
                         f"{fix}") from None
    with concurrent.futures.ThreadPoolExecutor(1) as thread:
        try:  # in a thread of its own: the caller may run an event loop
            identity = thread.submit(_identity, address).result()
        except (OSError, TimeoutError, ValueError) as error:
            identity = {"error": _error_line(error)}
    if identity.get("type") != "Scheduler":
        why = identity.get("error", "it does not say it is one").split(
            ": ", 1)[-1] or f"no answer within {SCHEDULER_HANDSHAKE:g} s"
        raise ValueError(f"{name}: what answers at {address} is no Dask "
                         f"scheduler ({why}); {fix}")
    return Client(address, timeout=SCHEDULER_HANDSHAKE)


def _identity(address: str) -> dict:
    """The ``identity`` reply of the Dask server at ``address`` (within
    SCHEDULER_HANDSHAKE s, else TimeoutError)."""
    import asyncio

    from distributed.comm import connect

    async def ask():
        comm = await connect(address, timeout=SCHEDULER_HANDSHAKE)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    reply = asyncio.run(asyncio.wait_for(ask(), SCHEDULER_HANDSHAKE))
    return reply if isinstance(reply, dict) else {}


def start_local_cluster(n_workers: int):
    """A ``distributed.LocalCluster`` of ``n_workers`` worker processes
    with one thread each, on 127.0.0.1 (no dashboard), whose scheduler runs
    a trial whose worker is lost once more (``allowed-failures`` =
    ALLOWED_WORKER_LOSSES); close it when done. The cores are for the
    trials: the workers do not sample their threads' stacks (Dask's
    profiler, every 10 ms: about 3 % of a core per idle worker, and it
    takes the GIL from the simulation); the scheduler and nannies, in
    this process, monitor every 2 s (tick 200 ms) and the workers' memory
    every 1 s (100 ms by default); and the scheduler does not look for
    work to steal every 100 ms (the runner keeps one trial per worker
    thread in flight: there is none). Their idle load falls from about 6 %
    of a core to 1.3 %, the workers' from 3.5 % to 0.6 %."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures":
                          ALLOWED_WORKER_LOSSES,
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.system-monitor.interval": "2s",
                          "distributed.admin.tick.interval": "200ms",
                          "distributed.worker.memory.monitor-interval": "1s",
                          "distributed.scheduler.work-stealing": False}):
        return LocalCluster(n_workers=n_workers, threads_per_worker=1,
                            processes=True, host="127.0.0.1",
                            dashboard_address=None,
                            silence_logs=logging.ERROR)


# -- the runner ---------------------------------------------------------------

class Runner:
    """Runs tasks on one executor; a context manager that starts the Dask
    executor (connects to the scheduler, or starts the local cluster) on
    entry and stops it on exit. Local processes are started by each
    :meth:`run` and stopped at its end.

    Args:
        executor: ``"local"`` (this process for jobs = 1, else a pool of
            ``jobs`` processes) or ``"dask"``.
        jobs: local processes, or the LocalCluster's worker processes (one
            thread each) when ``executor="dask"`` without ``scheduler``.
        scheduler: a running Dask scheduler, ``tcp://HOST:PORT``
            (``executor="dask"``; its workers must import this package).
        names: the argument names for the messages (e.g. the CLI flags).

    ValueError for bad arguments, and on entry for a scheduler address
    where nothing listens (at once when the connection is refused, after
    SCHEDULER_TIMEOUT s when nothing answers) or no Dask scheduler answers
    (SCHEDULER_HANDSHAKE s).
    """

    def __init__(self, executor: str = "local", jobs: int = 1,
                 scheduler: str | None = None, *,
                 names=("executor", "jobs", "scheduler")):
        check_executor(executor, jobs, scheduler, names=names)
        self.executor, self.jobs, self.scheduler = executor, jobs, scheduler
        self._names = names
        self._client = self._cluster = None

    @property
    def inline(self) -> bool:
        """Whether the trials run in this process."""
        return self.executor == "local" and self.jobs == 1

    def describe(self) -> str:
        """One line: where the trials run."""
        if self.inline:
            return "in this process"
        if self.executor == "local":
            return f"on {self.jobs} local processes"
        if self.scheduler:
            return f"on the Dask cluster at {self.scheduler}"
        return f"on a Dask LocalCluster of {self.jobs} workers"

    def __enter__(self):
        if self.executor == "dask":
            self._start_dask()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Stops what the runner started (idempotent)."""
        for part in ("_client", "_cluster"):
            handle = getattr(self, part)
            setattr(self, part, None)
            if handle is not None:
                try:
                    handle.close()
                except Exception:  # closing a half-dead cluster may fail
                    pass
        if self.inline:
            clear_cache()

    def _start_dask(self):
        from distributed import Client

        if self.scheduler:
            self._client = _connect(self.scheduler, self._names[2])
            return
        self._cluster = start_local_cluster(self.jobs)
        self._client = Client(self._cluster)

    @property
    def client(self):
        """The Dask client (``executor="dask"``, inside the ``with``)."""
        return self._client

    def run(self, tasks, *, journal=None, experiment: str = "",
            campaign: dict | None = None, resume: bool = False,
            progress: Callable | None = None) -> list[Outcome]:
        """Runs ``tasks`` (a sequence of :class:`Task`, run in that order
        as far as the executor allows) and returns their outcomes in the
        same order.

        Args:
            journal: the journal file (``DIR/trials.jsonl``) or None.
            experiment, campaign: what the journal's header records (the
                experiment's name, its options as a JSON-serialisable
                dict); a resumed journal's must be equal.
            resume: keep the results the journal holds (an errored trial is
                run again) and run the rest.
            progress: ``progress(done, total, outcome)`` after each
                finished trial (``done`` counts the resumed ones too).
        """
        tasks = list(tasks)
        if not all(isinstance(t, Task) for t in tasks):
            raise ValueError("tasks: must be runner.Task objects")
        keys = [t.key for t in tasks]
        if len(set(keys)) != len(keys):
            raise ValueError("tasks: keys must be unique")
        if resume and journal is None:
            raise ValueError("resume: needs a journal to resume from")
        if self.executor == "dask" and self._client is None:
            raise ValueError("runner: use it as `with Runner(...) as runner`"
                             " to start the Dask executor")
        outcomes = {}
        log = None
        if journal is not None:
            header = {"format": JOURNAL_FORMAT, "experiment": experiment,
                      "campaign": _normalized(campaign or {}),
                      "total": len(tasks)}
            log = _Journal(journal, header, resume)
            for task in tasks:
                record = log.done.get(task.key)
                if record is None or "result" not in record:
                    continue
                if record.get("params") != _normalized(task.params):
                    raise ValueError(
                        f"resume: trial {task.key} of {log.path} has other "
                        "parameters than this run's; use the same options, "
                        "or another output folder")
                outcomes[task.key] = Outcome(
                    task.key, task.params, result=record["result"],
                    meta=record.get("meta", {}))
        pending = [t for t in tasks if t.key not in outcomes]
        total = len(tasks)

        def finish(task, outcome):
            outcomes[task.key] = outcome
            if log is not None:
                log.write(outcome)
            if progress is not None:
                progress(len(outcomes), total, outcome)

        try:
            if not pending:
                pass
            elif self.inline:
                for task in pending:
                    finish(task, _outcome(task, _execute(task)))
            elif self.executor == "local":
                self._run_processes(pending, finish)
            else:
                self._run_dask(pending, finish)
        finally:
            if log is not None:
                log.close()
        return [outcomes[k] for k in keys]

    def _run_processes(self, pending, finish):
        """On a pool of ``jobs`` spawned processes, at most ``jobs`` tasks
        in flight, so each one is running. When a process dies the pool
        breaks and takes every task in flight with it; which one killed it
        is unknown, so each of them is run again alone (a pool of one):
        the one that breaks that pool too is recorded as lost, the others
        complete. A task is so run at most once more after its worker is
        lost."""
        queue = collections.deque(pending)
        suspects = collections.deque()
        context = multiprocessing.get_context("spawn")
        while queue or suspects:
            alone = bool(suspects)
            source, window = (suspects, 1) if alone else (queue, self.jobs)
            pool = concurrent.futures.ProcessPoolExecutor(
                window, mp_context=context)
            running = {}
            broken = False
            try:
                while (source or running) and not broken:
                    while source and len(running) < window:
                        task = source.popleft()
                        running[pool.submit(_execute, task)] = task
                    done, _ = concurrent.futures.wait(
                        running, return_when=concurrent.futures
                        .FIRST_COMPLETED)
                    ended = []
                    for future in done:
                        error = future.exception()
                        if isinstance(error, BrokenProcessPool):
                            broken = True
                        else:
                            ended.append((running.pop(future), future,
                                          error))
                    # The next trials first, then the bookkeeping (the
                    # journal's sync): the workers do not wait for it.
                    while source and len(running) < window and not broken:
                        task = source.popleft()
                        running[pool.submit(_execute, task)] = task
                    for task, future, error in ended:
                        finish(task, _outcome(task, future.result())
                               if error is None else _failed(task, error))
            except BaseException:  # interrupted: do not wait for the trials
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=not broken, cancel_futures=True)
            for task in running.values():  # lost with the broken pool
                if alone:
                    finish(task, _lost(task, "its worker process died "
                                             "twice, the second time "
                                             "running it alone"))
                else:
                    suspects.append(task)

    def _run_dask(self, pending, finish):
        """Keeps as many tasks in flight as the cluster has worker threads
        (asked again every WINDOW_REFRESH s, so workers that join are used),
        submitted in order, and collects them as they finish. Dask runs a
        task whose worker is lost again elsewhere; one lost
        ``allowed-failures`` + 1 times comes back as KilledWorker and is
        recorded as lost. With one task per thread in flight, a worker that
        dies takes only its own trial with it."""
        from distributed import KilledWorker, as_completed

        client = self._client
        run = uuid.uuid4().hex[:8]
        queue = collections.deque(pending)
        in_flight = {}
        completed = as_completed()
        submitted = 0
        window = {"size": 1, "asked": -math.inf}

        def submit():
            nonlocal submitted
            if time.monotonic() - window["asked"] > WINDOW_REFRESH:
                window["size"] = max(1, sum(client.nthreads().values()))
                window["asked"] = time.monotonic()
            while queue and len(in_flight) < window["size"]:
                task = queue.popleft()
                future = client.submit(_execute, task, pure=False,
                                       key=f"kinteach-{run}-{submitted}")
                submitted += 1
                in_flight[future] = task
                completed.add(future)

        try:
            submit()
            for future in completed:
                task = in_flight.pop(future)
                submit()  # the next trial first, then the bookkeeping
                try:
                    outcome = _outcome(task, future.result())
                except KilledWorker as error:
                    outcome = _lost(task, f"its worker died "
                                          f"({_error_line(error)})")
                except Exception as error:
                    outcome = _failed(task, error)
                finally:
                    future.release()
                finish(task, outcome)
        finally:
            if in_flight:
                client.cancel(list(in_flight))


def run_experiment(out_dir, make_tasks: Callable, *, experiment: str,
                   campaign: dict, executor: str = "local", jobs: int = 1,
                   scheduler: str | None = None, resume: bool = False,
                   progress: Callable | None = None,
                   in_process: bool = False) -> list[Outcome]:
    """An experiment's trials, run with the journal ``out_dir/trials.jsonl``:
    checks the arguments, starts the executor (so that an unreachable
    scheduler is reported before anything is written), creates
    ``out_dir``, makes the tasks (``make_tasks()``, in this process: the
    seeded generation) and runs them (:meth:`Runner.run`).

    ``progress(done, total, row)``: ``row`` is a trial's result, or for a
    failed trial {"key", "params", "error"}. ``in_process``: the tasks must
    run here (e.g. they show Meshcat); ValueError unless executor "local"
    with jobs = 1. Returns the outcomes in the tasks' order."""
    from kinteach_drake.fileio import check_output_dir, ensure_output_dir

    check_executor(executor, jobs, scheduler)
    if in_process and (executor != "local" or jobs != 1):
        raise ValueError("jobs: Meshcat shows the trials of one process; "
                         "use jobs=1 and the local executor")
    check_output_dir(out_dir)
    journal = check_resume(out_dir, resume)

    def report(done, total, outcome):
        progress(done, total, outcome.result if outcome.ok
                 else failure_rows([outcome])[0])

    with Runner(executor, jobs, scheduler) as pool:
        ensure_output_dir(out_dir)
        return pool.run(make_tasks(), journal=journal, experiment=experiment,
                        campaign=campaign, resume=resume,
                        progress=report if progress else None)


# -- progress -----------------------------------------------------------------

def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "—"
    seconds = int(round(seconds))
    if seconds >= 3600:
        return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"
    if seconds >= 60:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds} s"


class ProgressLine:
    """Progress lines on ``stream`` (default stderr): ``[done/total, rate
    trials/s, ETA …] text``. The rate counts the trials finished since the
    first call (so a resumed run's are not counted). With ``every`` > 0 s a
    line is printed at most that often (the first and the last always)."""

    def __init__(self, stream=None, *, every: float = 0.0,
                 clock: Callable = time.perf_counter):
        self.stream, self.every, self._clock = stream, every, clock
        self._origin = None
        self._last = -math.inf

    def status(self, done: int, total: int, now: float | None = None
               ) -> str:
        """``done/total, rate, ETA`` at ``now`` (default: the clock's
        time); the first call starts the clock."""
        now = self._clock() if now is None else now
        if self._origin is None:
            self._origin = (now, done)
        t0, done0 = self._origin
        rate = (done - done0) / (now - t0) if now > t0 and done > done0 \
            else math.nan
        if math.isfinite(rate) and rate > 0:
            eta = _duration((total - done) / rate)
            speed = (f"{rate:.2f} trials/s" if rate >= 0.1
                     else f"{60 * rate:.2f} trials/min")
        else:
            eta, speed = "—", "— trials/s"
        return f"{done}/{total}, {speed}, ETA {eta}"

    def __call__(self, done: int, total: int, text: str = ""):
        now = self._clock()
        if self.every > 0 and self._origin is not None and done < total \
                and now - self._last < self.every:
            return
        self._last = now
        line = f"[{self.status(done, total, now)}] {text}".rstrip()
        print(line, file=self.stream or sys.stderr, flush=True)


# -- the command line ---------------------------------------------------------

def add_arguments(parser, *, jobs_help: str = "local processes, or the "
                  "workers of the local Dask cluster"):
    """Adds --jobs, --executor, --scheduler and --resume to an experiment's
    ``parser``."""
    parser.add_argument("--jobs", type=int, default=1, help=jobs_help)
    parser.add_argument(
        "--executor", choices=EXECUTORS, default="local",
        help="local: this process (--jobs 1) or --jobs local processes; "
             "dask: the Dask scheduler at --scheduler, or a LocalCluster "
             "of --jobs workers")
    parser.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", default=None,
        help="a running Dask scheduler (with --executor dask)")
    parser.add_argument(
        "--resume", action="store_true",
        help=f"continue an interrupted run from OUT/{JOURNAL_NAME}")


CLI_NAMES = ("--executor", "--jobs", "--scheduler")
# An argument of the API -> its flag, for the messages of the command line.
OPTIONS = {"executor": "--executor", "jobs": "--jobs",
           "scheduler": "--scheduler", "resume": "--resume", "out": "--out"}


def check_args(args) -> None:
    """Checks an experiment's --executor, --jobs, --scheduler, --out,
    --resume (and --meshcat) before anything runs or is written; the
    ValueError names the flag."""
    from kinteach_drake.fileio import check_output_dir

    check_executor(args.executor, args.jobs, args.scheduler,
                   names=CLI_NAMES)
    if getattr(args, "meshcat", False) and args.executor != "local":
        raise ValueError("--meshcat: shows the trials in this process; "
                         "leave out --executor dask")
    check_output_dir(args.out, argument="--out")
    check_resume(args.out, args.resume, argument="--resume")


def progress_printer(describe: Callable, *, every: float = 0.0
                     ) -> Callable:
    """The ``progress(done, total, row)`` of an experiment's command: one
    :class:`ProgressLine` per finished trial (at most every ``every`` s)
    with ``describe(row)``."""
    line = ProgressLine(every=every)

    def progress(done, total, row):
        line(done, total, describe(row))
    return progress


def meshcat_if_asked(args):
    """A Meshcat with the default camera when the command's ``--meshcat``
    is set, else None."""
    if not getattr(args, "meshcat", False):
        return None
    from kinteach_drake.teach import StartMeshcatWithCamera
    return StartMeshcatWithCamera()


def run_options(args, meshcat=None) -> dict:
    """The keyword arguments ``jobs`` (1 with ``meshcat``), ``executor``,
    ``scheduler`` and ``resume`` of an experiment's ``run_*`` function
    from its command-line ``args``."""
    return {"jobs": 1 if meshcat is not None else args.jobs,
            "executor": args.executor, "scheduler": args.scheduler,
            "resume": args.resume}


@contextlib.contextmanager
def flag_errors():
    """Re-words a ValueError of the API (``"scheduler: ..."``) for the
    command line (``"--scheduler: ..."``)."""
    try:
        yield
    except ValueError as error:
        raise as_option_error(error, OPTIONS) from None
