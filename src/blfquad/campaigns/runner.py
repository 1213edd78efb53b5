"""Run a campaign: chunked tasks, atomic Parquet chunks, resume, progress, clean interruption.

:func:`run_campaign` splits the flights that are not yet in the results folder into tasks
(``chunk_size`` runs of one controller each), hands them to an executor — by default
:class:`LocalExecutor`, which uses every core with local worker processes, or
:class:`~blfquad.campaigns.dask_runner.DaskExecutor` for a Dask cluster — and writes every
finished task as one Parquet chunk, atomically (temporary file, ``fsync``, ``os.replace``).

Results folder (``--out``)::

    campaign.json        the campaign as run (with the scenario's text) and its fingerprint
    chunks/*.parquet     one file per finished task: <controller>-<first run>-<last run>
    runs.parquet         the final table, one row per (run, controller), sorted by run then by
                         the campaign's controller order; written when every flight is there
    summary.json, figures/*.png   (by :mod:`blfquad.campaigns.summary`)

Rerunning the same campaign on the same folder skips every flight already in a chunk; since a
row depends only on the campaign's fingerprint and the run's seed, the final table is identical
to an uninterrupted campaign's, whatever the interruptions, the chunk size or the executor.
Raising ``runs`` or adding a controller later reuses what is there.

Workers: local worker processes are this interpreter's, started once (ahead of the first
campaign with :func:`start_workers`, else by it) and reused by every later campaign of the
process; each builds a campaign's mission once and flies its tasks one run at a time.  A
worker that dies (killed, out of memory, a crash in compiled code) is replaced and its task is
flown again, up to ``retries`` more times; a task that still fails is reported with its runs
(none is dropped silently) and the campaign ends with exit code 1, so that a rerun retries it.
A Python exception inside one run is not a worker death: it becomes that run's row with outcome
``"error"`` and its message.
"""

from __future__ import annotations

import atexit
import errno
import fcntl
import hashlib
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import cast

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ..atomic import atomic_write, make_folder
from ..background import children_environment, fork_safe, sigint_ignored
from ..config import ConfigError
from .spec import Campaign

MANIFEST = "campaign.json"
CHUNKS = "chunks"
TABLE = "runs.parquet"
LOCK = ".lock"


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _row_key(table: pa.Table, i: int) -> str:
    return json.dumps({c: table.column(c)[i].as_py() for c in table.column_names},
                      sort_keys=True, default=str)


class CampaignError(RuntimeError):
    """A campaign that could not run (a worker that cannot start, a broken results folder)."""


# ---------------------------------------------------------------------------------------------
# tasks and events
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """``runs`` (run indices, ascending) of one ``controller``: one unit of work, one chunk."""

    controller: str
    runs: tuple

    @property
    def key(self) -> str:
        return f"{self.controller}-{self.runs[0]:07d}-{self.runs[-1]:07d}"

    def __len__(self) -> int:
        return len(self.runs)


@dataclass
class TaskEvent:
    """What an executor reports to :func:`run_campaign`.

    ``kind`` is ``"tick"`` (one flight of ``task`` done), ``"done"`` (``table`` holds the
    task's rows), ``"retry"`` (the task's worker died; it will be flown again) or ``"failed"``
    (the task gave up after its retries); ``reason`` says why for the last two.
    """

    kind: str
    task: Task
    table: pa.Table | None = None
    reason: str = ""


def plan_tasks(campaign: Campaign, done: set) -> list[Task]:
    """Tasks for the flights of ``campaign`` not in ``done`` (a set of ``(run, controller)``).

    Runs are grouped in aligned blocks of ``chunk_size``; blocks come in run order, each block
    for every controller before the next block, so an interrupted campaign has covered every
    controller evenly.
    """
    s = campaign.spec
    tasks = []
    for start in range(0, s.runs, s.chunk_size):
        block = range(start, min(start + s.chunk_size, s.runs))
        for ctrl in s.controllers:
            todo = tuple(r for r in block if (r, ctrl) not in done)
            if todo:
                tasks.append(Task(ctrl, todo))
    return tasks


# ---------------------------------------------------------------------------------------------
# the results folder
# ---------------------------------------------------------------------------------------------


def write_parquet(path: Path, table: pa.Table) -> Path:
    """Write an Arrow table as Parquet, atomically."""
    return atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def read_saved(out: Path, summary: str, table: str, what: str, spec_type):
    """A saved study in ``out``: its JSON summary (dict), its spec (``spec_type.from_dict`` of
    the summary's ``"spec"``) and its Parquet rows; a :class:`CampaignError` naming ``what``
    when any of them is missing or unreadable."""
    try:
        saved = json.loads((out / summary).read_text(encoding="utf-8"))
        return saved, spec_type.from_dict(saved["spec"]), pq.read_table(out / table)
    except (OSError, ValueError, KeyError) as err:
        raise CampaignError(f"{out}: no readable {what} ({err})") from None


class ResultStore:
    """The results folder of one campaign (layout in the module docstring).

    Parameters
    ----------
    out : Path
        The folder (created if missing).
    campaign : Campaign
    restart : bool
        Delete the chunks and table already there (of this or another campaign) first.

    Raises
    ------
    ConfigError
        If the folder holds results of a campaign with another fingerprint (and not
        ``restart``): mixing them would make a table no single campaign produces.
    """

    def __init__(self, out: str | Path, campaign: Campaign, restart: bool = False):
        self.out = Path(out)
        self.campaign = campaign
        self.chunks = self.out / CHUNKS
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out} exists and is not a folder")
        manifest = self.out / MANIFEST
        self.checksums: dict[str, str] = {}
        self._lock_fd: int | None = None
        if restart:
            pass  # the chunks go once the folder is locked (open)
        elif manifest.exists():
            old = _read_manifest(manifest)
            self.checksums = dict(old.get("chunks") or {})
            if old.get("fingerprint") != campaign.fingerprint:
                raise ConfigError(
                    f"--out {self.out} holds results of another campaign (scenario, overrides, "
                    f"seed, record_rate, sensor_rate or vary differ: fingerprint "
                    f"{str(old.get('fingerprint'))[:12]} != {campaign.fingerprint[:12]}); use "
                    f"another --out, or --restart to discard them")
        elif self.chunks.exists() and any(self.chunks.glob("*.parquet")):
            raise ConfigError(f"--out {self.out} has chunks but no {MANIFEST}; use --restart "
                              f"or another --out")

    def lock(self) -> None:
        """Take the folder's exclusive lock (``.lock``, holding our PID), or raise naming the
        PID of the writer that holds it."""
        make_folder(self.out)
        fd = os.open(self.out / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            if err.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                os.close(fd)
                raise
            try:
                pid = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            except OSError:
                pid = "?"
            os.close(fd)
            raise CampaignError(f"--out {self.out} is in use by another campaign writer (pid "
                                f"{pid}); wait for it to end, or use another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            try:
                os.ftruncate(self._lock_fd, 0)
            except OSError:
                pass
            # unlocked before closed: a worker forked while it was held has a copy of the
            # descriptor, which would hold the lock for as long as the worker lives
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def open(self, restart: bool = False) -> None:
        """Lock the folder, create it, write the manifest, remove temporary files of killed
        writers (and, with ``restart``, the chunks and table already there)."""
        self.lock()
        if restart:
            for p in [*self.chunks.glob("*.parquet"), self.out / TABLE]:
                p.unlink(missing_ok=True)
            self.checksums = {}
        make_folder(self.chunks)
        for tmp in [*self.chunks.glob(".*.tmp"), *self.out.glob(".*.tmp")]:
            tmp.unlink(missing_ok=True)
        # a chunk without a checksum was written by a writer killed before it recorded it (or
        # by a version that kept none): written atomically, so it is adopted if it reads
        for p in self.chunk_files():
            if p.name not in self.checksums:
                self.checksums[p.name] = file_sha256(p)
        self.write_manifest()

    def write_manifest(self) -> None:
        text = json.dumps(dict(fingerprint=self.campaign.fingerprint,
                               campaign=self.campaign.to_payload(),
                               chunks=dict(sorted(self.checksums.items()))),
                          indent=1, default=str)

        def write(tmp: str) -> None:
            Path(tmp).write_text(text + "\n", encoding="utf-8")

        atomic_write(self.out / MANIFEST, write)

    def verify(self, p: Path) -> None:
        """Raise naming chunk ``p`` if its bytes differ from the checksum in the manifest."""
        want = self.checksums.get(p.name)
        if want is not None and file_sha256(p) != want:
            raise CampaignError(f"{p}: damaged or changed since it was written (its SHA-256 "
                                f"differs from {MANIFEST}'s); delete it to fly its runs again")

    def chunk_files(self) -> list[Path]:
        return sorted(self.chunks.glob("*.parquet"))

    def done(self) -> set[tuple[int, str]]:
        """``(run, controller)`` of every flight in a chunk."""
        out: set[tuple[int, str]] = set()
        for p in self.chunk_files():
            self.verify(p)
            try:
                t = pq.read_table(p, columns=["run", "controller"])
            except (OSError, pa.ArrowException) as err:  # not ours, or damaged after writing
                raise CampaignError(f"{p}: unreadable Parquet chunk ({err}); delete it to fly "
                                    f"its runs again") from None
            out.update(zip(t.column("run").to_pylist(), t.column("controller").to_pylist()))
        return out

    def write_chunk(self, task: Task, table: pa.Table) -> Path:
        if table.num_rows != len(task):
            raise CampaignError(f"task {task.key} returned {table.num_rows} rows for "
                                f"{len(task)} runs")
        path = write_parquet(self.chunks / f"{task.key}.parquet", table)
        self.checksums[path.name] = file_sha256(path)
        self.write_manifest()
        return path

    def read_all(self) -> pa.Table | None:
        """Every chunk's rows for this campaign's runs and controllers, sorted; None if none."""
        s = self.campaign.spec
        tables = []
        for p in self.chunk_files():
            self.verify(p)
            try:
                tables.append(pq.read_table(p))
            except (OSError, pa.ArrowException) as err:
                raise CampaignError(f"{p}: unreadable Parquet chunk ({err}); delete it to fly "
                                    f"its runs again") from None
        if not tables:
            return None
        table = pa.concat_tables(tables, promote_options="none")
        order = {c: i for i, c in enumerate(s.controllers)}
        runs = table.column("run").to_pylist()
        ctrls = table.column("controller").to_pylist()
        keep = [(r, order[c], i) for i, (r, c) in enumerate(zip(runs, ctrls))
                if r < s.runs and c in order]
        keep.sort()
        seen: dict[tuple[int, int], int] = {}
        idx = []
        for r, c, i in keep:
            if (r, c) in seen:  # two writers' chunkings overlap: fine if the rows agree
                if _row_key(table, seen[(r, c)]) == _row_key(table, i):
                    continue
                raise CampaignError(f"run {r} of {s.controllers[c]} is in two chunks of "
                                    f"{self.chunks} with different rows; use --restart")
            seen[(r, c)] = i
            idx.append(i)
        return table.take(pa.array(idx, pa.int64()))

    def write_table(self, table: pa.Table) -> Path:
        return write_parquet(self.out / TABLE, table)


def read_results(out: str | Path) -> tuple[Campaign, pa.Table | None]:
    """The campaign of a results folder and its rows (final table, else the chunks so far)."""
    out = Path(out)
    manifest = out / MANIFEST
    if not manifest.is_file():
        raise ConfigError(f"{out}: no {MANIFEST}: not a campaign results folder")
    data = _read_manifest(manifest)
    try:
        campaign = Campaign.from_payload(data["campaign"])
    except (KeyError, TypeError) as err:
        raise ConfigError(f"{manifest}: not a campaign manifest (missing {err})") from None
    if (out / TABLE).is_file():
        try:
            return campaign, pq.read_table(out / TABLE)
        except (OSError, pa.ArrowException) as err:
            raise CampaignError(f"{out / TABLE}: unreadable ({err}); delete it and rerun the "
                                f"sweep to rebuild it from the chunks") from None
    store = ResultStore.__new__(ResultStore)
    store.out, store.campaign, store.chunks = out, campaign, out / CHUNKS
    store.checksums, store._lock_fd = dict(data.get("chunks") or {}), None
    return campaign, store.read_all()


def _read_manifest(manifest: Path) -> dict:
    from ..config import read_text

    try:
        data = json.loads(read_text(manifest, "campaign manifest"))
    except ValueError as err:  # ConfigError is one
        raise ConfigError(f"{manifest}: unreadable ({_first(err)}); use --restart or another "
                          f"--out") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{manifest}: not a campaign manifest; use --restart or another --out")
    return data


def _first(err: Exception) -> str:
    return (str(err).splitlines() or [type(err).__name__])[0]


# ---------------------------------------------------------------------------------------------
# the local executor: warm worker processes on this machine
# ---------------------------------------------------------------------------------------------
def default_workers() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover (not Linux)
        return os.cpu_count() or 1


def _watch_parent(parent: int | None, period: float = 0.5) -> None:
    """End this worker soon after its parent dies (a SIGKILLed sweep leaves no orphans flying)."""
    if parent is None:
        return

    def watch() -> None:
        while True:
            time.sleep(period)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=watch, name="blfquad-parent-watch", daemon=True).start()


#: Missions a worker keeps built (one :class:`~blfquad.campaigns.flight.Flyer` per campaign,
#: the most recently sent): the campaigns of one ``reproduce`` come back to a mission at most a
#: few campaigns later, and a Flyer is small next to the worker's imports.
FLYERS_KEPT = 4


def _send_quietly(conn: Connection, msg) -> None:
    try:
        conn.send(msg)
    except (OSError, EOFError):
        pass


def _worker_main(conn: Connection, parent_pid: int | None, inherited: tuple = ()) -> None:
    """A local worker: import what flying needs, then serve the parent until told to stop.

    From the parent: ``("campaign", key, payload)`` (build that campaign's
    :class:`~blfquad.campaigns.flight.Flyer`, kept under ``key``), ``("task", task_id, key,
    controller, runs)`` (fly them with the Flyer of ``key``) or None (stop).  To the parent:
    ``("tick", task_id, None)`` after every flight, ``("done", task_id, table)``, ``("error",
    task_id, traceback)`` (the task raised outside a run) and ``("init-error", key, traceback)``
    (this worker cannot fly: it exits).  The imports come before any message, so a worker
    started ahead of its first campaign is warm when the campaign arrives; they load nothing
    compiled, so they cannot race the parent's :func:`warm_up` on Numba's cache files.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if inherited:  # a fork's copies of the parent's ends of the workers' pipes: closed, the
        null = os.open(os.devnull, os.O_RDWR)  # numbers kept (their objects live on here)
        for fd in inherited:
            os.dup2(null, fd)
        os.close(null)
    _watch_parent(parent_pid)
    try:
        from .flight import Flyer  # most of a worker's start: NumPy, Numba, the package
    except BaseException:
        _send_quietly(conn, ("init-error", None, traceback.format_exc()))
        return
    flyers: dict[str, Flyer] = {}
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if msg is None:
            return
        if msg[0] == "campaign":
            _, key, payload = msg
            try:
                flyers.pop(key, None)  # newest last, whatever was there
                flyers[key] = Flyer(Campaign.from_payload(payload))
            except BaseException:
                _send_quietly(conn, ("init-error", key, traceback.format_exc()))
                return
            while len(flyers) > FLYERS_KEPT:  # oldest first (the parent mirrors this)
                del flyers[next(iter(flyers))]
            continue
        _, task_id, key, controller, runs = msg

        def tick(tid: int = task_id) -> None:
            conn.send(("tick", tid, None))

        try:
            table = flyers[key].fly_chunk(controller, runs, tick=tick)
            conn.send(("done", task_id, table))
        except (EOFError, OSError, BrokenPipeError):
            return
        except BaseException:
            conn.send(("error", task_id, traceback.format_exc()))


def warm_up(campaign: Campaign, tasks: Sequence[Task] = ()) -> None:
    """Compile (or load from Numba's cache) everything the campaign's flights run.

    Flies run 0 of every controller for two physics steps in this process, alone and, if one
    of ``tasks`` will fly as a block (:meth:`~.flight.Flyer.fly_chunk` flies a chunk's runs
    together on one thread: from ``BLOCK_MIN_RUNS``), as a block too.  Workers sent the
    campaign afterwards find every function in the on-disk cache (workers forked afterwards
    have it loaded); without this, workers flying together on a cold cache compile the same
    functions at once and can corrupt the cache index.
    """
    from ..sim.simulate import BLOCK_MIN_RUNS, RunSpec, flies_blocks, simulate_many
    from .flight import Flyer

    blocks = any(len(t) >= BLOCK_MIN_RUNS for t in tasks)
    flyer = Flyer(campaign)
    setup = flyer.setup(campaign.seed_of(0), run=0)
    for name in campaign.spec.controllers:
        ctrl, kw = flyer.build(name, setup)
        spec = RunSpec.of(dict(kw, controller=ctrl, duration=2.0 / flyer.physics_rate))
        simulate_many([spec], workers=1)
        if blocks and flies_blocks(spec):
            simulate_many([spec], workers=1, blocks=True)
    # pyarrow imports pandas (where installed) at the first table it builds, 0.3 s here: this
    # process builds one anyway; done here, workers forked after it do not each import it
    pa.Table.from_pylist([], schema=flyer.schema)


def balance_tasks(tasks: Sequence[Task], workers: int, per_worker: int = 4) -> list[Task]:
    """``tasks`` split (never merged) into pieces of at most ``ceil(flights / (workers ×
    per_worker))`` runs, so that the workers end together.

    A campaign smaller than ``workers × chunk_size`` otherwise ends on one worker flying its
    last whole chunk while the others wait (40 runs in chunks of 25 on two workers: 25 against
    15).  A piece is a task like any other (its own chunk, named by its runs), so resuming and
    the final table do not depend on it; large campaigns keep their ``chunk_size``.
    """
    flights = sum(len(t) for t in tasks)
    size = max(1, math.ceil(flights / (max(1, workers) * per_worker)))
    out: list[Task] = []
    for t in tasks:
        pieces = math.ceil(len(t) / size)
        step = math.ceil(len(t) / pieces)
        out += [Task(t.controller, t.runs[i:i + step]) for i in range(0, len(t), step)]
    return out


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    task_id: int | None = None
    alive: bool = True
    campaigns: list = field(default_factory=list)  # keys of the Flyers it holds, oldest first


def _spawn_state() -> tuple:
    """What a spawned worker inherits at its start and keeps: the environment, the import path
    and the working folder.  Workers started under another state are not reused."""
    return (tuple(sorted(os.environ.items())), tuple(sys.path), os.getcwd())


class _Workers:
    """Warm worker processes of this interpreter: started once (possibly ahead of the first
    campaign, :func:`start_workers`), lent to one :meth:`LocalExecutor.execute` at a time and
    stopped at exit (:func:`stop_workers`)."""

    def __init__(self, start_method: str | None):
        self.start_method = start_method
        self.state = _spawn_state()
        self.workers: list[_Worker] = []
        self.lock = threading.Lock()  # held by the execute call flying on them

    def live(self) -> list[_Worker]:
        """The workers still running (a dead one is dropped; its death, if it held a task, was
        handled by the run that lent it)."""
        self.workers[:] = [w for w in self.workers if w.alive and w.process.is_alive()]
        return list(self.workers)

    def forks(self) -> bool:
        """Whether the next worker started is a fork of this process (start method None)."""
        return self.start_method is None and fork_safe()

    def start(self, workers: int) -> _Worker:
        """Start one worker, of ``workers`` sharing the cores (its BLAS pools are sized for
        that: :func:`~blfquad.background.child_environment`)."""
        forks = self.forks()
        ctx = mp.get_context("fork" if forks else self.start_method or "spawn")
        parent, child = ctx.Pipe(duplex=True)
        # a fork closes its copies of the other workers' pipes, so that a worker still sees
        # the end of the file when the parent goes
        others = tuple(w.conn.fileno() for w in self.live()) + (parent.fileno(),) if forks else ()
        # type: ignore: typeshed's BaseContext (what get_context(str) returns) declares
        # no Process; every concrete context has one
        p = ctx.Process(  # type: ignore[attr-defined]
            target=_worker_main, args=(child, os.getpid(), others), daemon=True,
            name="blfquad-campaign-worker")
        # the worker is born ignoring Ctrl-C (the parent handles it), with its environment
        with sigint_ignored(), children_environment(workers):
            p.start()
        child.close()
        w = _Worker(p, parent)
        self.workers.append(w)
        return w

    def fill(self, n: int) -> None:
        """Start workers until ``n`` are running."""
        for _ in range(n - len(self.live())):
            self.start(n)

    @staticmethod
    def stop(w: _Worker) -> None:
        """Stop worker ``w`` now: it holds nothing that is not in the parent (which writes every
        chunk), so an interpreter slow to tear down is not waited for."""
        w.alive = False
        if w.process.is_alive():
            w.process.terminate()
            w.process.join(timeout=5)
        if w.process.is_alive():
            w.process.kill()
            w.process.join(timeout=5)
        try:
            w.conn.close()
        except OSError:
            pass

    def close(self) -> None:
        for w in self.workers:
            self.stop(w)
        self.workers.clear()


_POOLS: dict[str | None, _Workers] = {}
_POOLS_LOCK = threading.Lock()
_AT_EXIT: list[bool] = []  # stop_workers registered with atexit


def _shared_pool(start_method: str | None) -> _Workers:
    """This interpreter's warm workers for ``start_method`` (replaced when the environment,
    the import path or the working folder changed since they were started)."""
    with _POOLS_LOCK:
        if not _AT_EXIT:
            atexit.register(stop_workers)
            _AT_EXIT.append(True)
        pool = _POOLS.get(start_method)
        if pool is not None and pool.state != _spawn_state() and pool.lock.acquire(False):
            try:
                pool.close()
            finally:
                pool.lock.release()
            pool = None
        if pool is None:
            pool = _POOLS[start_method] = _Workers(start_method)
        return pool


def start_workers(workers: int | None = None, start_method: str | None = None) -> None:
    """Start this interpreter's warm campaign workers now, without waiting for them.

    Call it before the work that precedes a campaign (loading and designing the mission,
    compiling), so the workers' imports overlap it: :class:`LocalExecutor` then finds them
    ready.  They stay until the interpreter exits (or :func:`stop_workers`) and fly every later
    campaign of this process.  Does nothing while a campaign is flying on them.  Where the
    workers can be forks of this process (``start_method`` None and
    :func:`~blfquad.background.fork_safe` when the campaign flies), not calling it is faster:
    :class:`LocalExecutor` then forks them after the campaign's warm-up, with its imports and
    compiled code (``blfquad sweep``); a process that may have another thread by then
    (``blfquad reproduce``: the one serving :class:`~blfquad.background.Beside`) calls it.

    Parameters
    ----------
    workers : int, optional
        How many; default every core this process may use.
    start_method : str, optional
        As :class:`LocalExecutor`'s.
    """
    pool = _shared_pool(start_method)
    if pool.lock.acquire(False):
        try:
            pool.fill(int(workers or default_workers()))
        finally:
            pool.lock.release()


def stop_workers() -> None:
    """Stop this interpreter's warm campaign workers (registered with :mod:`atexit`)."""
    with _POOLS_LOCK:
        pools = list(_POOLS.values())
        _POOLS.clear()
    for pool in pools:
        pool.close()


def _payload_key(payload: dict) -> str:
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class LocalExecutor:
    """Fly tasks on local worker processes, one task per worker at a time.

    Parameters
    ----------
    workers : int, optional
        Processes; default every core this process may use.
    retries : int
        Extra attempts for a task whose worker died (or whose task raised outside a run).
    start_method : str, optional
        ``multiprocessing`` start method.  Default: a worker is a fork of this process, started
        after the campaign's warm-up, where that is safe
        (:func:`~blfquad.background.fork_safe`: Linux, no other thread, Numba's parallel
        threads not launched), so it starts with the imports and the compiled code; else
        ``"spawn"``, a clean interpreter that imports what flying needs and loads the compiled
        code from Numba's cache (1.5 s and more of CPU each, issue #29).  Scripts that call
        :func:`run_campaign` need the usual ``if __name__ == "__main__":`` guard (spawn).
    warm_up : bool
        Fly every controller for two physics steps in this process first (see
        :func:`warm_up`), so that the workers load the compiled code from Numba's cache
        instead of compiling it at the same time (which races on the cache files).

    Notes
    -----
    The workers are this interpreter's, not the executor's: started once (by the first
    campaign, or ahead of it by :func:`start_workers`), they are reused by every later
    campaign and every ``LocalExecutor`` of the process (each worker builds a campaign's
    mission once and keeps the last :data:`FLYERS_KEPT`), and stopped at exit.  A campaign
    started while another one is flying on them gets workers of its own, stopped when it ends.
    Before the campaign's own warm-up, the executor tops the workers up so that their start
    overlaps it; tasks are split by :func:`balance_tasks` so that the workers end together.

    A small pool of our own (pipes and process sentinels) rather than
    :class:`concurrent.futures.ProcessPoolExecutor`: when a worker dies the latter breaks the
    whole pool and fails every pending task alike, so it cannot tell which task was on the dead
    worker, which is what retrying and reporting need.
    """

    def __init__(self, workers: int | None = None, retries: int = 2,
                 start_method: str | None = None, warm_up: bool = True):
        self.workers = int(workers or default_workers())
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.retries = int(retries)
        self.start_method = start_method
        self.warm_up = bool(warm_up)
        self.worker_pids: list[int] = []  # every worker that flew for it, for reports and tests
        self.description = f"{self.workers} local worker process(es)"

    def execute(self, campaign: Campaign, tasks: Sequence[Task]) -> Iterator[TaskEvent]:
        """Fly ``tasks``; yield :class:`TaskEvent` s as they happen (see :class:`TaskEvent`)."""
        tasks = balance_tasks(tasks, self.workers)
        shared = _shared_pool(self.start_method)
        pool = shared if shared.lock.acquire(False) else _Workers(self.start_method)
        try:
            run = _Run(self, pool, campaign, tasks)
            try:
                forks = pool.forks()
                if not forks:
                    run.enlist()  # before the warm-up: the workers' imports overlap it
                if self.warm_up:
                    warm_up(campaign, tasks)
                if forks:
                    from ..sim.engine import finish_background

                    finish_background()  # no compile child for the forks to inherit
                    run.enlist()
                yield from run.fly()
            finally:
                run.release()
        finally:
            if pool is shared:
                pool.lock.release()
            else:
                pool.close()

    @staticmethod
    def _death(w: _Worker) -> str:
        w.process.join(timeout=5)
        code = w.process.exitcode
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"worker pid {w.process.pid} died ({name})"
        return f"worker pid {w.process.pid} died (exit code {code})"


def _pid(w: _Worker) -> int:
    pid = w.process.pid
    assert pid is not None  # started
    return pid


class _Run:
    """One :meth:`LocalExecutor.execute` call on borrowed workers: which task each worker
    holds, the queue, the attempts, and what a message, a dead worker or the end does to them."""

    def __init__(self, executor: LocalExecutor, pool: _Workers, campaign: Campaign,
                 tasks: Sequence[Task]):
        self.executor = executor
        self.pool = pool
        self.payload = campaign.to_payload()
        self.key = _payload_key(self.payload)
        self.by_id = dict(enumerate(tasks))
        self.queue = deque(self.by_id)
        self.attempts = {i: 0 for i in self.by_id}
        self.workers: list[_Worker] = []
        self.init_failures: list[str] = []

    def enlist(self) -> None:
        """Take the workers this run needs from the pool, starting the missing ones."""
        n = min(self.executor.workers, len(self.queue))
        self.pool.fill(n)
        self.workers = self.pool.live()[:n]
        self.executor.worker_pids += [_pid(w) for w in self.workers]

    def start(self) -> None:
        w = self.pool.start(self.executor.workers)
        self.executor.worker_pids.append(_pid(w))
        self.workers.append(w)

    def fly(self) -> Iterator[TaskEvent]:
        """Hand out the tasks and report what the workers say until every task is settled."""
        n = self.executor.workers
        while True:
            self.workers[:] = [w for w in self.workers if w.alive]
            busy = [w for w in self.workers if w.task_id is not None]
            if not self.queue and not busy:
                return
            while len(self.workers) < min(n, len(self.queue) + len(busy)):
                self.start()
            yield from self.assign()
            handles: dict[Connection | int, _Worker] = {}
            for w in self.workers:
                if w.alive:
                    handles[w.conn] = w
                    handles[w.process.sentinel] = w
            for h in wait(list(handles), timeout=1.0):
                # wait() returns items of its argument; typeshed widens them
                w = handles[cast("Connection | int", h)]
                if not w.alive:
                    continue
                if h is w.conn:
                    yield from self.receive(w)
                elif not w.process.is_alive() or w.process.exitcode is not None:
                    yield from self.drain(w)

    def assign(self, only: _Worker | None = None) -> Iterator[TaskEvent]:
        """Send the next queued task to every idle worker (or to ``only``), preceded by the
        campaign when the worker does not hold its mission yet."""
        for w in self.workers if only is None else [only]:
            if w.alive and w.task_id is None and self.queue:
                tid = self.queue.popleft()
                t = self.by_id[tid]
                try:
                    if self.key not in w.campaigns:
                        w.conn.send(("campaign", self.key, self.payload))
                        w.campaigns.append(self.key)
                        del w.campaigns[:-FLYERS_KEPT]  # as the worker forgets them
                    w.conn.send(("task", tid, self.key, t.controller, list(t.runs)))
                    w.task_id = tid
                except (OSError, BrokenPipeError):
                    self.queue.appendleft(tid)
                    yield from self.lost(w, "worker pipe closed")

    def receive(self, w: _Worker) -> Iterator[TaskEvent]:
        """One message of worker ``w``: a flight done, a task's rows, its error, or its start
        failing."""
        try:
            kind, tid, data = w.conn.recv()
        except (EOFError, OSError):
            yield from self.lost(w, LocalExecutor._death(w))
            return
        if kind == "error":
            w.task_id = None
            yield from self.retry(tid, f"task raised: {data.strip().splitlines()[-1]}")
        elif kind == "init-error":
            yield from self.not_started(w, data)
        else:
            yield from self.report(w, kind, tid, data)

    def report(self, w: _Worker, kind: str, tid: int, data,
               more: bool = True) -> Iterator[TaskEvent]:
        """A ``"tick"`` (one flight) or ``"done"`` (the task's rows) of worker ``w``; after a
        ``"done"`` the worker gets its next task (unless ``more`` is false: it died) before the
        parent writes the chunk, so that it does not wait for the disk."""
        if kind == "tick":
            yield TaskEvent("tick", self.by_id[tid])
        elif kind == "done":
            w.task_id = None
            if more:
                yield from self.assign(only=w)
            yield TaskEvent("done", self.by_id[tid], table=data)

    def not_started(self, w: _Worker, data: str) -> Iterator[TaskEvent]:
        """Worker ``w`` could not import or build its flyer: it exits; its task goes back to the
        queue (no attempt charged) and a new worker is started; the third such failure ends the
        campaign."""
        self.init_failures.append(data)
        if len(self.init_failures) >= 3:
            raise CampaignError(f"workers could not start ({len(self.init_failures)} times); "
                                f"the last one said:\n{data}")
        self.pool.stop(w)  # it exits by itself; this reaps it and closes its pipe
        if w.task_id is not None:
            self.queue.appendleft(w.task_id)
            yield TaskEvent("retry", self.by_id[w.task_id], reason=(
                "a worker could not start: " + data.strip().splitlines()[-1]))
            w.task_id = None

    def drain(self, w: _Worker) -> Iterator[TaskEvent]:
        """Worker ``w`` died: report what it sent before dying, then count the death."""
        try:
            while w.conn.poll():
                kind, tid, data = w.conn.recv()
                yield from self.report(w, kind, tid, data, more=False)
        except (EOFError, OSError):
            pass
        yield from self.lost(w, LocalExecutor._death(w))

    def lost(self, w: _Worker, reason: str) -> Iterator[TaskEvent]:
        w.alive = False
        try:
            w.conn.close()
        except OSError:
            pass
        w.process.join(timeout=5)
        tid, w.task_id = w.task_id, None
        if tid is not None:
            yield from self.retry(tid, reason)

    def retry(self, tid: int, reason: str) -> Iterator[TaskEvent]:
        self.attempts[tid] += 1
        n, retries = self.attempts[tid], self.executor.retries
        if n <= retries:
            self.queue.appendleft(tid)
            yield TaskEvent("retry", self.by_id[tid],
                            reason=f"{reason}; attempt {n + 1} of {retries + 1}")
        else:
            yield TaskEvent("failed", self.by_id[tid],
                            reason=f"{reason}; gave up after {n} attempt(s)")

    def release(self) -> None:
        """The run ends (every task settled, or Ctrl-C, an error, the caller stopping): a worker
        still flying a task of it is stopped (its late messages must not reach the next run);
        the idle ones stay in the pool, warm."""
        for w in self.workers:
            if w.alive and w.task_id is not None:
                self.pool.stop(w)


class InProcessExecutor:
    """Fly tasks one after another in this process (debugging, tiny campaigns, notebooks).

    Same rows as the other executors; a crash here is a crash of the caller.
    """

    description = "this process"

    def execute(self, campaign: Campaign, tasks: Sequence[Task]) -> Iterator[TaskEvent]:
        from .flight import Flyer

        flyer = Flyer(campaign)
        for t in tasks:
            yield TaskEvent("done", t, table=flyer.fly_chunk(t.controller, t.runs))


# ---------------------------------------------------------------------------------------------
# the campaign
# ---------------------------------------------------------------------------------------------
@dataclass
class CampaignReport:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    out : Path
    flights : int
        Flights of the campaign (runs × controllers).
    reused : int
        Already in the folder when it started (a resume).
    flown : int
        Flown now.
    physics_steps : int
        Physics steps of the flights flown now.
    wall_s : float
        Wall time of the flying, s.
    first_s : float
        Wall time until the first flight was done, s (worker start-up, mission building; a
        chunk's runs fly together, so its first flight is done with the chunk's last).
    retries, failures : list of str
        Tasks retried after a worker died / given up, with their runs and why.
    interrupted : bool
        Stopped by Ctrl-C (what finished is kept).
    table : pyarrow.Table or None
        The final table (None unless every flight is there).
    executor : str
    """

    out: Path
    flights: int
    reused: int = 0
    flown: int = 0
    physics_steps: int = 0
    wall_s: float = 0.0
    first_s: float = math.nan
    retries: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    interrupted: bool = False
    table: pa.Table | None = None
    executor: str = ""

    @property
    def complete(self) -> bool:
        return self.table is not None

    @property
    def steps_per_second(self) -> float:
        """Vehicle-steps per second: physics steps flown now over the wall time."""
        return self.physics_steps / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def missing(self) -> int:
        return self.flights - self.reused - self.flown

    def finished(self, what: str) -> pa.Table:
        """The final table; :class:`CampaignError` naming ``what``, why it is not finished and
        the folder a rerun resumes otherwise (what was flown is kept)."""
        if self.table is None:
            why = "interrupted" if self.interrupted else "; ".join(self.failures) or "incomplete"
            raise CampaignError(f"{what}: {why} (rerun to resume {self.out})")
        return self.table


def _progress(total: int, initial: int, enabled: bool):
    """A tqdm bar on a terminal; in a log, plain lines (at most one every 10 s and the last)."""
    from ..progress import bar

    return bar(total, initial=initial, unit="flight", disable=not enabled, every=10.0,
               dynamic_ncols=True, file=sys.stderr, smoothing=0.1, desc="flights")


def run_campaign(campaign: Campaign, out: str | Path, *, executor=None, progress: bool = True,
                 restart: bool = False, on_event: Callable[[TaskEvent], None] | None = None
                 ) -> CampaignReport:
    """Fly every flight of ``campaign`` not yet in ``out``; write chunks and the final table.

    Parameters
    ----------
    campaign : Campaign
        A checked campaign (:func:`~blfquad.campaigns.spec.load_campaign`).
    out : str or Path
        Results folder (see the module docstring); rerunning resumes.
    executor : LocalExecutor or DaskExecutor, optional
        Default :class:`LocalExecutor` on every core.
    progress : bool
        Show a progress bar (flights done, rate, time left) on stderr.
    restart : bool
        Discard what the folder holds first.
    on_event : callable, optional
        Called with every executor :class:`TaskEvent` (after it is handled).

    Returns
    -------
    CampaignReport
        Ctrl-C returns a report with ``interrupted=True`` (finished chunks are kept) instead of
        raising.
    """
    store = ResultStore(out, campaign, restart=restart)
    store.open(restart=restart)
    try:
        return _run(campaign, store, out, executor, progress, on_event)
    finally:
        store.unlock()


def _run(campaign, store, out, executor, progress, on_event) -> CampaignReport:
    s = campaign.spec
    wanted = {(r, c) for r in range(s.runs) for c in s.controllers}
    done = store.done() & wanted
    tasks = plan_tasks(campaign, done)
    executor = executor or LocalExecutor()
    report = CampaignReport(Path(out), flights=len(wanted), reused=len(done),
                            executor=getattr(executor, "description", type(executor).__name__))
    ticks: dict = {}
    bar = _progress(len(wanted), len(done), progress)
    t0 = time.perf_counter()
    try:
        if tasks:
            for ev in executor.execute(campaign, tasks):
                key = ev.task.key
                if ev.kind in ("tick", "done") and report.first_s != report.first_s:
                    report.first_s = time.perf_counter() - t0
                if ev.kind == "tick":
                    ticks[key] = ticks.get(key, 0) + 1
                    bar.update(1)
                elif ev.kind == "done":
                    store.write_chunk(ev.task, ev.table)
                    bar.update(len(ev.task) - ticks.pop(key, 0))
                    report.flown += len(ev.task)
                    report.physics_steps += int(pc.sum(ev.table.column("physics_steps")).as_py()
                                                or 0)
                elif ev.kind in ("retry", "failed"):
                    bar.update(-ticks.pop(key, 0))
                    runs = f"runs {ev.task.runs[0]}..{ev.task.runs[-1]} of {ev.task.controller}"
                    (report.retries if ev.kind == "retry" else report.failures).append(
                        f"{runs}: {ev.reason}")
                    bar.write(f"{'retrying' if ev.kind == 'retry' else 'FAILED'} {runs}: "
                              f"{ev.reason}", file=sys.stderr)
                if on_event is not None:
                    on_event(ev)
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        report.wall_s = time.perf_counter() - t0
        bar.close()
    if not report.interrupted and not report.failures:
        table = store.read_all()
        n = 0 if table is None else table.num_rows
        if n == len(wanted):
            store.write_table(table)
            report.table = table
        else:  # never silently: an executor that ended without every flight is a failure
            report.failures.append(f"{len(wanted) - n} flight(s) missing after the executor "
                                   f"finished")
    return report

