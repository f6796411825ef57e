"""The stage order: the one place that joins I/O to computation.

``run_pipeline`` reads the manifest and configuration, plans which recordings changed, runs the
per-recording task (ingest -> numeric kernels -> per-recording Parquet results) in a process pool
or on a Dask cluster, then builds a new results database from the warehouse, runs the set-based
stages (SQL files in ``sql/`` and the cross-recording Python stages) in order, writes the reports,
and swaps the database into place atomically.
"""
from __future__ import annotations

import concurrent.futures as cf
import datetime as dt
import errno
import logging
import os
import shutil
import sys
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import duckdb
import numpy as np
import pandas as pd

from pipeline import code_version, page_cache, quick, set_stages, stages
from pipeline import db as dbm
from pipeline.checks import check_span
from pipeline.config import Config, load_config
from pipeline.errors import ConfigError, DataError, DiskFullError, PdrError
from pipeline.ingest import IngestResult, Samples, TooLongError, ingest_samples, read_arrays
from pipeline.ingest import connect as ingest_connect
from pipeline.manifest import Manifest, RecordingSpec, pdr_mode_problems, read_manifest
from pipeline.parallel import check_scheduler, parse_scheduler, run_tasks, start_fork_server, stop_pool, worker_pool
from pipeline.paths import default_config_path, default_out_dir
from pipeline.state import fingerprint, fingerprint_dict, load_state, save_state
from pipeline.timing import StageTimer, max_rss_mb
from pipeline.warehouse import parquet_whole, partition_key, samples_path

log = logging.getLogger("pdr-batch")

#: Per-recording result tables written by the kernels stage, one Parquet file per recording.
PER_RECORDING_TABLES = stages.PER_RECORDING_TABLES


@dataclass
class RunSummary:
    run_id: str
    out_dir: Path
    n_recordings: int
    n_ok: int
    n_failed: int
    n_skipped: int
    failures: list[tuple[str, str]] = field(default_factory=list)
    reports: list[Path] = field(default_factory=list)
    report_failures: list[tuple[str, str]] = field(default_factory=list)  # (page, error)
    #: manifest problems that concern no recording (rows ignored), as `check` prints them
    manifest_notes: list[str] = field(default_factory=list)
    broken_checks: list[tuple[str, int, str]] = field(default_factory=list)  # (check, rows, example)


def results_path(out_dir: Path, table: str, key: str) -> Path:
    return Path(out_dir) / "warehouse" / "results" / table / f"{key}.parquet"


# ---------------------------------------------------------------------------------------------
# The per-recording task (runs in a worker process or on a Dask worker)
# ---------------------------------------------------------------------------------------------

@dataclass
class RecordingWork:
    """The state of one per-recording task, handed from stage to stage (pipeline/stages.py)."""
    spec: RecordingSpec
    data_dir: Path
    out_dir: Path
    config: Config
    row: dict
    timer: StageTimer
    memory_budget_mb: float | None
    warnings: list[str] = field(default_factory=list)
    info: IngestResult | None = None  # once ingested
    samples: Samples | None = None  # the ingested samples, until the kernels take them
    budget_keys: list[str] = field(default_factory=list)  # the noise-budget cache entries it used


def ingest_stage(w: RecordingWork) -> None:
    """The recording's file into its warehouse samples (SI units, sorted time stamps); what ingest
    found goes into its `recordings` row. Fails a recording too long for a worker's memory."""
    spec = w.spec
    budget = _dask_worker_budget() or w.memory_budget_mb
    with w.timer("ingest"):
        con = ingest_connect(threads=1)
        try:
            info, w.samples = ingest_samples(spec, w.data_dir, samples_path(w.out_dir, spec.recording_id),
                                             w.config.ingest, con=con,
                                             processing_rate_hz=w.config.preprocess.target_rate_hz,
                                             max_samples=max_samples(budget))
        except TooLongError as exc:  # stopped reading at the budget: fails alone, with the advice
            check_memory(exc.n_samples, None, budget)
            raise
        finally:
            con.close()
    check_span(spec, info)
    w.info = info
    w.warnings += info.warnings
    w.row.update(fs_hz=info.fs_hz, fs_nominal_hz=info.fs_nominal_hz, n_samples=info.n_samples,
                 duration_s=info.duration_s, t_first_s=info.t_first_s, has_gyro=info.has_gyro,
                 median_norm_ms2=info.median_norm_ms2, n_gaps=info.n_gaps,
                 missing_fraction=info.missing_fraction, gravity_free=info.gravity_free,
                 flatline=bool(info.flat_intervals_s))
    check_memory(info.n_samples, info.fs_hz, budget, info.duration_s, w.config.preprocess.target_rate_hz)


def kernels_stage(w: RecordingWork) -> None:
    """The numeric kernels (pipeline.recording) on the warehouse samples; their tables into the
    recording's warehouse results."""
    from pipeline.recording import process_recording

    info = w.info
    assert info is not None, "the ingest stage runs first"
    path = samples_path(w.out_dir, w.spec.recording_id)
    if w.samples is None:
        with w.timer("read_samples"):
            w.samples = Samples(*read_arrays(path))
    # the samples as written to the warehouse: t_s float64, acc/gyro float32; the store is their
    # only holder, so that a long recording can let go of them (pipeline.recording.RELEASE_ABOVE)
    store = _WarehouseSamples(w.samples, path)
    w.samples = None
    assert store.smp is not None
    tables, more = process_recording(store.smp.t_s, store.smp.acc, store.smp.gyro, info.fs_hz, w.spec, w.config,
                                     ingest=info, timer=w.timer, raw_store=store,
                                     budget_cache=set_stages.noise_budget_cache(w.out_dir, w.config),
                                     budget_used=w.budget_keys)
    del store
    w.warnings += more
    with w.timer("write_results"):
        _write_results(tables, w.out_dir, partition_key(w.spec.recording_id), w.spec.recording_id)


ABANDONED = "the run that started this task has ended; the task stopped without saving its results"


class Abandoned(Exception):
    """The run that started a recording task has ended (finished, interrupted or killed and
    followed by another run): the task stops without writing its state."""


def abandoned(out_dir: Path, owner: str | None) -> bool:
    """Whether the run ``owner`` (the pid its process wrote into OUT's lock file, as a string) no
    longer holds OUT: the lock file is emptied when a run ends, however it ends short of a
    SIGKILL, and holds the next run's pid once another run has started."""
    if owner is None:
        return False
    try:
        return (Path(out_dir) / dbm.LOCK_NAME).read_text().strip() != owner
    except OSError:
        return True


def recording_task(spec: RecordingSpec, data_dir: str, out_dir: str, config: Config, fp: dict,
                   on_stage: Callable[[str], None] | None = None, memory_budget_mb: float | None = None,
                   owner: str | None = None) -> dict:
    """Walk the recording stages of pipeline/stages.py for one recording; write its warehouse
    files and state; return its row.

    The row carries ``stage_timings``, [(stage, seconds, max_rss_mb)], which the caller moves to
    the `stage_timings` table; ``on_stage`` (in-process runs only) is told each stage as it starts.
    A recording whose estimated peak memory exceeds ``memory_budget_mb`` (MB; None = this
    worker's share, :func:`memory_budget`) fails before its samples are loaded.
    ``owner``: the run that submitted the task (:func:`abandoned`); a task whose run has ended
    stops before its next stage and writes no state (a Dask worker keeps running a task whose
    client is gone).
    Never raises for a data problem: a failure is returned as ``status = 'failed'`` with the error.
    """
    out_dir_p = Path(out_dir)
    key = partition_key(spec.recording_id)
    row = base_row(spec)
    started = time.perf_counter()
    rid = spec.recording_id[:30]
    timer = StageTimer(on_start=(lambda stage: on_stage(f"{rid}: {stage}")) if on_stage else None)
    work = RecordingWork(spec, Path(data_dir), out_dir_p, config, row, timer, memory_budget_mb,
                         warnings=list(spec.warnings))
    try:
        for stage in stages.recording_stages():
            if abandoned(out_dir_p, owner):
                raise Abandoned()
            stage.function()(work)
        row.update(status="ok", error=None)
    except Abandoned:
        row.update(status="failed", error=ABANDONED)
    except DiskFullError:
        raise  # the run stops: it is not this recording's fault
    except PdrError as exc:
        row.update(status="failed", error=str(exc))
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise dbm.disk_full(out_dir_p, exc) from None
        tb = traceback.format_exc(limit=6)
        row.update(status="failed", error=f"internal error ({type(exc).__name__}: {exc}); please report it. {tb}")
    except duckdb.IOException as exc:
        if dbm.is_disk_full(exc):
            raise dbm.disk_full(out_dir_p, exc) from None
        tb = traceback.format_exc(limit=6)
        row.update(status="failed", error=f"internal error ({type(exc).__name__}: {exc}); please report it. {tb}")
    except MemoryError:
        row.update(status="failed", error="ran out of memory processing this recording")
    except Exception as exc:  # a bug, not a data problem: keep the traceback for the maintainers
        tb = traceback.format_exc(limit=6)
        row.update(status="failed", error=f"internal error ({type(exc).__name__}: {exc}); please report it. {tb}")
    warnings = work.warnings
    row["warnings"] = "; ".join(warnings) if warnings else None
    row["processing_s"] = time.perf_counter() - started
    row["processed_at"] = dt.datetime.now(dt.timezone.utc).isoformat()
    if row["status"] != "failed" and abandoned(out_dir_p, owner):
        row.update(status="failed", error=ABANDONED)
    if row["status"] == "failed":
        for table in PER_RECORDING_TABLES:
            results_path(out_dir_p, table, key).unlink(missing_ok=True)
    if row["error"] == ABANDONED:  # another run may own OUT now: its state is not ours to write
        return dict(row, stage_timings=timer.records, warning_list=warnings)
    fault_point("task", spec.recording_id)
    try:
        save_state(out_dir_p, key, {"fingerprint": fp, "row": row, "noise_budget_keys": work.budget_keys})
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise dbm.disk_full(out_dir_p, exc) from None
        raise
    return dict(row, stage_timings=timer.records, warning_list=warnings)


class _WarehouseSamples:
    """The raw samples of the task, dropped and read back from the warehouse file on request
    (:class:`pipeline.recording.RawStore`)."""

    def __init__(self, smp: Samples, path: Path):
        self.smp: Samples | None = smp
        self.path = path

    def release(self) -> None:
        self.smp = None

    def reload(self):
        return read_arrays(self.path)


def _write_results(tables: dict[str, pd.DataFrame], out_dir: Path, key: str, recording_id: str) -> None:
    """Each per-recording table to its Parquet file (replaced atomically; an empty table removes it)."""
    for table in PER_RECORDING_TABLES:
        path = results_path(out_dir, table, key)
        df = tables.get(table)
        if df is None or df.empty:
            path.unlink(missing_ok=True)
            continue
        df = df.copy()
        df.insert(0, "recording_id", recording_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".parquet.tmp")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, path)


#: Peak resident memory of a per-recording task: a fixed part (the interpreter and its libraries,
#: about 410 MB resident once numba has compiled the Allan kernel, MB) plus a part per raw sample
#: (bytes): the float32 samples with float64 time (28 bytes), the 25 Hz signals (about 30 bytes of
#: float64 per raw sample at 100 Hz) or the heading's float64 rate and angle, whichever stage is
#: running, and its blocks. bench/memory.py --hours 24 (8.64 M samples, acc + gyro at 100 Hz):
#: 941 MB peak for the whole run, i.e. about 60 bytes per sample over the fixed part.
TASK_BASE_MB = 450.0
TASK_BYTES_PER_SAMPLE = 64.0
#: The same split into what scales with the raw samples (bytes per raw sample: float32 samples and
#: float64 time, their blocks) and what scales with the resampled signals (bytes per sample at the
#: processing rate: float64 signals of the kernels); 28 + 144 / 4 = 64 for 100 Hz in, 25 Hz out.
RAW_BYTES_PER_SAMPLE = 28.0
PROCESSED_BYTES_PER_SAMPLE = 144.0


def estimated_peak_mb(n_samples: int, n_processed: float | None = None) -> float:
    """Estimated peak memory (MB) of the per-recording task for ``n_samples`` raw samples and
    ``n_processed`` samples at the processing rate (duration s × target rate Hz; None: a quarter of
    the raw samples, i.e. 100 Hz in, 25 Hz out)."""
    if n_processed is None:
        n_processed = n_samples / 4.0
    return TASK_BASE_MB + (RAW_BYTES_PER_SAMPLE * n_samples + PROCESSED_BYTES_PER_SAMPLE * n_processed) / 2**20


def max_samples(budget_mb: float | None) -> int | None:
    """The most raw samples a task may read within ``budget_mb`` (MB; None or inf: no limit)."""
    if budget_mb is None or not np.isfinite(budget_mb):
        return None
    return max(0, int((budget_mb - TASK_BASE_MB) * 2**20 / TASK_BYTES_PER_SAMPLE))


def memory_budget(config: Config, jobs: int) -> float:
    """MB a per-recording task may use: ``[run] memory_per_worker_mb``, else physical memory / jobs."""
    if config.run.memory_per_worker_mb > 0:
        return float(config.run.memory_per_worker_mb)
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):  # not POSIX: no check
        return float("inf")
    return phys / max(1, jobs)


def _dask_worker_budget() -> float | None:
    """The memory limit (MB) of the Dask worker running this task, if any."""
    distributed = sys.modules.get("distributed")  # loaded in a Dask worker; never imported here
    if distributed is None:
        return None
    try:
        limit = distributed.get_worker().memory_manager.memory_limit
    except (ValueError, AttributeError):
        return None
    return limit / 2**20 if limit else None


def check_memory(n_samples: int, fs_hz: float | None, budget_mb: float | None,
                 duration_s: float | None = None, processing_rate_hz: float | None = None) -> None:
    """Fail (DataError) a recording too long to process in ``budget_mb`` (MB).

    The numeric stages hold the whole recording in memory (the filters and the Allan analysis run
    over all of it), so a recording longer than a worker's memory allows fails alone with what to
    do. The estimate counts the raw samples and the resampled length (``duration_s`` s ×
    ``processing_rate_hz`` Hz), so a few samples spread over years fail too. Ingest stops reading
    such a file once it has read more rows than :func:`max_samples` (then ``fs_hz`` is None and
    ``n_samples`` is the rows read so far).
    """
    if budget_mb is None or not np.isfinite(budget_mb):
        return
    n_proc = duration_s * processing_rate_hz if duration_s is not None and processing_rate_hz else None
    need = estimated_peak_mb(n_samples, n_proc)
    if need > budget_mb:
        if fs_hz and duration_s is not None and n_proc is not None and n_proc > n_samples / 4.0:
            size = (f"{n_samples} samples over {duration_s / 3600:.1f} h, i.e. {n_proc:.3g} samples at the processing "
                    f"rate {processing_rate_hz:g} Hz, need about")
        elif fs_hz:
            size = f"{n_samples} samples ({n_samples / fs_hz / 3600:.1f} h at {fs_hz:.0f} Hz) need about"
        else:
            size = f"more than {n_samples} samples (the file was not read further) need over"
        raise DataError(
            f"too long to process in memory: {size} {need / 1024:.1f} GB, more than the {budget_mb / 1024:.1f} GB "
            "one worker may use; split the file into shorter recordings (e.g. one per day), run with fewer "
            "--jobs, or raise [run] memory_per_worker_mb (check time_unit if the duration is not what you recorded)")


def _task(kind: str, *args):
    """What a worker runs: ``recording_task(*args)`` or the simulation (``compute_simulation``)."""
    if kind == "simulate":
        return set_stages.compute_simulation(*args)
    return recording_task(*args)


def fault_point(phase: str, subject: str | None = None) -> None:
    """A named point of a run where the fault-injection tests stop or kill the process.

    ``PDR_BATCH_FAULT=kill:<phase>`` SIGKILLs the process there, ``stop:<phase>`` sends it SIGSTOP
    (the test then kills it); phases: ``workers`` (the parent, after the first recording is done,
    with the worker pids on stderr), ``task`` (a worker, its recording's results written, before
    it saves its state; ``kill:task:<recording_id>`` only that recording's), ``build``
    (the database is built, not yet checkpointed), ``swap`` (the new database is in place, the
    pages are not), ``pages`` (the first page is written). Unset, it does nothing.
    """
    spec = os.environ.get("PDR_BATCH_FAULT")
    if not spec or ":" not in spec:
        return
    action, _, rest = spec.partition(":")
    where, _, who = rest.partition(":")
    if where != phase or (who and who != subject):
        return
    import multiprocessing
    import signal

    children = " ".join(str(c.pid) for c in multiprocessing.active_children())
    sys.stderr.write(f"pdr-batch fault point {phase}: pid {os.getpid()} children {children}\n")
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGSTOP if action == "stop" else signal.SIGKILL)


def base_row(spec: RecordingSpec) -> dict:
    """The `recordings` row of a recording before processing (manifest columns)."""
    return {
        "recording_id": spec.recording_id, "path": spec.path, "manifest_row": spec.row,
        "subject": spec.subject, "placement": spec.placement, "activity": spec.activity,
        "purpose": spec.purpose, "calibration_group": spec.calibration_group, "split": spec.split,
        "walked_distance_m": spec.walked_distance_m, "true_steps": spec.true_steps,
        "x0_m": spec.x0_m, "y0_m": spec.y0_m, "psi0_rad": spec.psi0_rad, "returns_to_start": spec.returns_to_start,
        "fs_hz": None, "fs_nominal_hz": spec.sample_rate_hz, "n_samples": None, "duration_s": None,
        "t_first_s": None, "has_gyro": bool(spec.gyro_columns), "median_norm_ms2": None, "n_gaps": None,
        "missing_fraction": None, "gravity_free": None, "flatline": None, "status": "failed", "error": None, "warnings": None,
        "processing_s": None, "processed_at": None, "reused": False,
    }


# ---------------------------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------------------------

#: How many recordings a warning of identical text is logged for (the rest are counted at the end).
REPEATED_WARNINGS_SHOWN = 3


class _Progress:
    """A rich progress bar on a terminal (recordings done / to do, and the current stage); on a
    pipe (cron) a log line per failure only."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        self.done = 0
        self.said: dict[str, int] = {}  # warning text -> recordings that had it (the log repeats one at most 3 times)
        if enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), TimeRemainingColumn(), transient=False)
            self.bar.start()
            self.task = self.bar.add_task("recordings", total=total or 1, completed=0 if total else 1)

    def stage(self, text: str) -> None:
        """Show the current stage (``recording: stage`` or a set stage or report page)."""
        if self.bar is not None:
            self.bar.update(self.task, description=text[:60])

    def advance(self, row: dict, warnings: list[str] | None = None) -> None:
        """One recording done: its row (``recordings``) and its warnings one by one (None: the
        row's ``warnings`` text is one warning)."""
        self.done += 1
        if self.bar is not None:
            self.bar.update(self.task, advance=1, description=f"recordings (last: {row['recording_id'][:30]})")
        if row["status"] == "failed":
            log.warning("recording %s failed: %s", row["recording_id"], (row["error"] or "").splitlines()[0])
        elif row.get("warnings") and self.bar is None:
            # no bar (--quiet, cron): the log is where a user looks, one line per recording processed;
            # a warning that many recordings share (an accelerometer-only folder's "no gyro") thrice,
            # each warning counted on its own (a recording's other warnings are still shown)
            texts = [" ".join(str(w).split()) for w in (warnings if warnings else [row["warnings"]])]
            shown = []
            for text in dict.fromkeys(texts):
                self.said[text] = self.said.get(text, 0) + 1
                if self.said[text] <= REPEATED_WARNINGS_SHOWN:
                    shown.append(text)
            if shown:
                log.warning("recording %s: %s", row["recording_id"], "; ".join(shown))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.update(self.task, description="done")
            self.bar.stop()
        for text, n in self.said.items():
            if n > REPEATED_WARNINGS_SHOWN:
                log.warning("%d more recordings with the same warning (recordings.warnings has each): %s",
                            n - REPEATED_WARNINGS_SHOWN, text if len(text) <= 120 else text[:117] + "...")


# ---------------------------------------------------------------------------------------------
# The run
# ---------------------------------------------------------------------------------------------

def run_pipeline(data_dir: Path, out_dir: Path | None = None, config_path: Path | None = None,
                 jobs: int | None = None, scheduler: str | None = None,
                 progress: bool | None = None, force: bool = False) -> RunSummary:
    """Run the whole pipeline over a data folder; see DESIGN §3–§5.

    The new database is built beside the old one and swapped in atomically; the pages are
    written after the swap, from the new database. A non-empty OUT without the pdr-batch marker
    is refused unless ``force``. With ``jobs`` > 1 the workers come from a fresh fork server
    (:func:`pipeline.parallel.worker_pool`) that imports the calling script as a module, so a
    script that calls this needs the usual ``if __name__ == "__main__":`` guard.

    Raises
    ------
    ManifestError, ConfigError
        When the manifest or configuration is unusable as a whole (nothing is processed).
    PdrError
        OUT is not usable (another run holds it, not ours, not writable, the disk is full, its
        run history cannot be read).
    """
    data_dir = Path(data_dir)
    out_dir = Path(out_dir) if out_dir else default_out_dir(data_dir)
    quick_key = quick.start_key(data_dir, out_dir, config_path)  # what this run reads, before it reads it
    manifest = read_manifest(data_dir)
    quick_key["recordings"] = quick.recording_files(
        [(str(data_dir / s.path), str(data_dir / s.gyro_path) if s.gyro_path else None) for s in manifest.recordings])
    notes = [f"{p.severity}: {p}" for p in manifest.problems if p.recording_id is None]
    if config_path is None:
        config_path = default_config_path(data_dir)
    with quick.warnings_logged() as config_warnings:
        config = load_config(config_path)
    notes += [f"{p.severity}: {p}" for p in pdr_mode_problems(manifest, config.classify.pdr_modes)]
    if jobs is None:
        jobs = config.run.jobs
    if jobs < 0:
        raise ConfigError(f"--jobs must be 0 (all cores) or more, got {jobs}")
    jobs = jobs or os.cpu_count() or 1
    if scheduler:
        check_scheduler(scheduler, jobs)
    local_cluster = bool(scheduler) and parse_scheduler(scheduler or "", jobs)[0] == "local"
    if jobs > 1 or local_cluster:
        start_fork_server(dask=local_cluster)  # it imports the workers' libraries meanwhile
    if progress is None:
        progress = sys.stderr.isatty()

    dbm.claim_output_folder(out_dir, force)
    with dbm.run_lock(out_dir):
        dbm.write_marker(out_dir)
        history = read_history(out_dir)
        started_at = dt.datetime.now(dt.timezone.utc)
        run_id = started_at.strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
        bar = _Progress(0, progress)
        try:
            t0 = time.perf_counter()
            rows, n_skipped, timings = _process_all(manifest, data_dir, out_dir, config, jobs, scheduler, bar)
            timings.append(("run", "per-recording stages (wall clock)", None, time.perf_counter() - t0, max_rss_mb()))
            key = set_inputs_key(manifest, rows, config, out_dir)
            reuse = _reusable(history, key, out_dir)
            set_timer = StageTimer(on_start=lambda stage: bar.stage(f"set stage: {stage}"))
            with dbm.building_database(out_dir) as building:
                if reuse:  # nothing the set stages read changed: the previous database's tables
                    with set_timer("previous database copied (set inputs unchanged)"):
                        shutil.copyfile(out_dir / dbm.DB_NAME, building)
                con = duckdb.connect(str(building), config=dbm.BUILD_CONFIG)
                try:
                    build = stages.Build(con, config, out_dir, manifest=manifest, rows=rows, timer=set_timer, run={
                        "run_id": run_id, "started_at": started_at, "history": history,
                        "data_dir": str(data_dir.resolve()), "n_skipped": n_skipped, "timings": timings,
                        "jobs": jobs, "set_inputs_key": key}, reused=reuse)
                    build_database(build)
                    fault_point("build")
                    n_ok = sum(r["status"] == "ok" for r in rows)
                    n_failed = len(rows) - n_ok
                    broken = [(str(c), int(n), str(e or "")) for c, n, e in con.execute(
                        "select rule, n_failing, example from checks where n_failing > 0 order by rule").fetchall()]
                    for check, n, example in broken:
                        log.error("check failed: %s (%d rows), e.g. %s", check, n, example)
                    con.execute("checkpoint").fetchall()
                finally:
                    con.close()
                dbm.swap_into_place(building, out_dir)
            fault_point("swap")
            prune_noise_budget_cache(out_dir, config, rows)
            if set_stages.prune_simulate_cache(out_dir, config):
                log.info("removed the simulation tables of other [simulate] parameters or code from %s",
                         set_stages.simulate_root(out_dir, config))
            # a reused database: its tables but those written again have the digests taken last run
            digests = page_cache.known_digests(out_dir, _last_run_id(history), stages.rewritten_tables() + ("checks",)) \
                if reuse else {}
            # with jobs > 1 the pages but run.md in page workers (pipeline.parallel.worker_pool)
            reports = rebuild_reports(out_dir, locked=True, progress=bar, reuse=True, jobs=jobs, digests=digests)
            page_cache.save_digests(out_dir, run_id, digests)
            # the next run may be answered quickly; not when loading the configuration warns (a renamed
            # key): every run says that, the quick answer would not
            if not n_failed and not broken and not reports.failed and not config_warnings:
                quick.record(out_dir, quick_key, len(rows), notes)
        finally:
            bar.close()
    failures = [(r["recording_id"], r["error"] or "") for r in rows if r["status"] != "ok"]
    return RunSummary(run_id, out_dir, len(rows), n_ok, n_failed, n_skipped, failures=failures,
                      reports=reports.written, report_failures=reports.failed, manifest_notes=notes,
                      broken_checks=broken)


def prune_noise_budget_cache(out_dir: Path, config: Config, rows: list[dict]) -> int:
    """Remove the noise budgets of OUT/warehouse/simulate/noise_budget that no recording of this
    run uses (each ok recording's state lists the entries its budget read or wrote; a reused
    recording's are those of the run that processed it); returns how many files were removed.
    A cache outside OUT (``PDR_BATCH_SIMULATE_CACHE``, shared by several output folders) is left
    alone, and so is any cache when a recording's state predates the list (it cannot say)."""
    from pipeline.recording import prune_noise_budgets

    cache = set_stages.noise_budget_cache(out_dir, config)
    if not set_stages.inside(cache, out_dir):
        return 0
    keep: set[str] = set()
    for row in rows:
        if row.get("status") != "ok":
            continue
        state = load_state(out_dir, partition_key(row["recording_id"])) or {}
        if "noise_budget_keys" not in state:
            return 0
        keep.update(state["noise_budget_keys"] or ())
    n = prune_noise_budgets(cache, keep)
    if n:
        log.info("removed %d noise budget(s) no recording uses from %s", n, cache)
    return n


def set_inputs_key(manifest: Manifest, rows: list[dict], config: Config, out_dir: Path) -> str:
    """A digest of everything the set stages read (:data:`pipeline.stages.SET_INPUTS`).

    The manifest (every recording's manifest hash and whether it is usable), the recordings' rows
    without their per-run columns, each ok recording's fingerprint and the size and mtime of its
    warehouse result files, the configuration and the code version. Equal keys: equal tables.
    """
    import hashlib
    import json

    from pipeline.schema import PER_RUN_COLUMNS
    from pipeline.state import load_state

    per_run = set(PER_RUN_COLUMNS["recordings"])
    parts: list = [code_version(), config.hash, [(s.recording_id, s.manifest_hash(), s.ok) for s in manifest.recordings]]
    for row in rows:
        parts.append({k: v for k, v in row.items() if k not in per_run})
        if row.get("status") != "ok":
            continue
        key = partition_key(row["recording_id"])
        parts.append((load_state(out_dir, key) or {}).get("fingerprint"))
        for table in PER_RECORDING_TABLES:
            try:
                st = results_path(out_dir, table, key).stat()
            except FileNotFoundError:
                parts.append((table, None))
                continue
            parts.append((table, st.st_size, st.st_mtime_ns))
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _last_run_id(history: pd.DataFrame) -> str | None:
    return None if history.empty else str(history.sort_values("started_at").iloc[-1]["run_id"])


def _reusable(history: pd.DataFrame, key: str, out_dir: Path) -> bool:
    """Whether the database in place was built from set inputs with this ``key`` (the last run's
    ``set_inputs_key``) and is complete (no write-ahead log beside it)."""
    final = out_dir / dbm.DB_NAME
    if history.empty or "set_inputs_key" not in history.columns or not final.is_file():
        return False
    if Path(str(final) + ".wal").exists():
        return False
    last = history.sort_values("started_at").iloc[-1]
    return bool(last["set_inputs_key"] == key)


#: (phase, stage, recording_id or None, seconds, max_rss_mb) rows of the `stage_timings` table.
Timing = tuple[str, str, "str | None", float, float]


def _warehouse_whole(out_dir: Path, recording_id: str) -> bool:
    """Whether a recording's warehouse files (its samples, and each result file it has) are whole
    Parquet files (:func:`pipeline.warehouse.parquet_whole`); a damaged one (cut short by a full
    disk, a copy or a backup that stopped) is said on stderr, and the recording is processed again."""
    key = partition_key(recording_id)
    files = [samples_path(out_dir, recording_id)] + [results_path(out_dir, t, key) for t in PER_RECORDING_TABLES]
    if not files[0].exists():
        return False
    damaged = [f for f in files if f.exists() and not parquet_whole(f)]
    if damaged:
        log.warning("recording %s: its warehouse file(s) %s are damaged (cut short?): processed again",
                    recording_id, ", ".join(str(f.relative_to(out_dir)) for f in damaged))
    return not damaged


def _process_all(manifest: Manifest, data_dir: Path, out_dir: Path, config: Config, jobs: int,
                 scheduler: str | None, bar: _Progress) -> tuple[list[dict], int, list[Timing]]:
    """Plan and run the per-recording tasks; returns every recording's row, the skip count and
    the per-recording stage timings."""
    rows: dict[int, dict] = {}
    todo: list[tuple[int, RecordingSpec, dict]] = []
    n_skipped = 0
    config_hash, version = config.hash, code_version()  # once: the hash serialises the whole configuration
    for i, spec in enumerate(manifest.recordings):
        if not spec.ok:
            row = base_row(spec)
            row.update(status="failed", error="; ".join(spec.errors),
                       warnings="; ".join(spec.warnings) or None)
            rows[i] = row
            continue
        key = partition_key(spec.recording_id)
        previous = load_state(out_dir, key)
        try:
            fp = fingerprint(data_dir / spec.path, spec.manifest_hash(), config_hash, version, previous,
                             also=(data_dir / spec.gyro_path,) if spec.gyro_path else ())
        except OSError as exc:
            row = base_row(spec)
            row.update(status="failed", error=f"file {spec.path!r} cannot be read: {exc.strerror}")
            rows[i] = row
            continue
        fpd = fingerprint_dict(fp)
        prev_fp = (previous or {}).get("fingerprint")
        prev_row = (previous or {}).get("row")
        if (prev_fp and prev_row and prev_row.get("status") == "ok"
                and all(prev_fp.get(k) == fpd[k] for k in ("content_hash", "manifest_hash", "config_hash", "code_version"))
                and _warehouse_whole(out_dir, spec.recording_id)):
            prev_row = dict(prev_row, reused=True)
            rows[i] = prev_row
            n_skipped += 1
            continue
        todo.append((i, spec, fpd))

    timings: list[Timing] = []
    if bar.bar is not None:
        bar.bar.update(bar.task, total=max(len(todo), 1), completed=0 if todo else 1)

    args: list[tuple] = []
    in_process = not scheduler and (jobs <= 1 or len(todo) <= 1)
    if not in_process and not set_stages.simulate_cached(out_dir, config):
        # The simulation needs no recording: a worker computes it beside them (cached for the set
        # stage); first, so that it is not the last task left, with the other workers idle.
        args.append(("simulate", str(out_dir), config))
    first = len(args)  # todo[k] is task first + k

    def done(k: int, result: dict | None, error: str | None) -> None:
        if k < first:  # the simulation task: its tables are in the cache now (or recomputed later)
            if error:
                log.warning("the simulation task failed (%s); the simulate stage computes it", error)
            timings.extend(("set", stage, None, sec, rss) for stage, sec, rss in (result or {}).get("stage_timings", []))
            return
        i, spec, fpd = todo[k - first]
        if result is None:
            result = base_row(spec)
            result.update(status="failed", error=error)
            save_state(out_dir, partition_key(spec.recording_id), {"fingerprint": fpd, "row": result})
        timings.extend(("recording", stage, spec.recording_id, sec, rss)
                       for stage, sec, rss in result.pop("stage_timings", []))
        warning_list = result.pop("warning_list", None)
        rows[i] = result
        bar.advance(result, warning_list)
        fault_point("workers")

    budget = None if scheduler else memory_budget(config, 1 if in_process else min(jobs, len(todo)))
    args += [("recording", spec, str(data_dir), str(out_dir), config, fpd,
              bar.stage if in_process else None, budget, str(os.getpid())) for i, spec, fpd in todo]
    run_tasks(_task, args, jobs, scheduler, done)
    return [rows[i] for i in sorted(rows)], n_skipped, timings


def read_history(out_dir: Path) -> pd.DataFrame:
    """The previous runs (table `runs` of the current OUT/results.duckdb); empty when there is none.

    Raises
    ------
    PdrError
        When results.duckdb exists but cannot be read (held read-write by another program, not a
        DuckDB file): the run stops rather than lose the history.
    """
    path = out_dir / dbm.DB_NAME
    if not path.exists():
        return pd.DataFrame()
    try:
        with duckdb.connect(str(path), read_only=True) as old:
            if "runs" not in dbm.table_names(old):
                return pd.DataFrame()  # e.g. written by `pdr-batch simulate` alone
            return old.execute("select * from runs").fetchdf()
    except duckdb.Error as exc:
        advice = dbm.held_advice(exc) or "; if another program has it open for writing, close it and run again"
        raise PdrError(f"cannot read the run history in {path}: {str(exc).splitlines()[0]}{advice} "
                       "(nothing was changed)") from None


def _runs_table(history: pd.DataFrame, this_run: dict) -> pd.DataFrame:
    """The previous runs' history plus this run."""
    now = pd.DataFrame([this_run])
    return pd.concat([history, now], ignore_index=True) if not history.empty else now


# ---------------------------------------------------------------------------------------------
# Set-based stages
# ---------------------------------------------------------------------------------------------

def build_database(build: stages.Build) -> None:
    """Walk the set stages of pipeline/stages.py on the new database: the public tables from the
    warehouse, classification, the SQL files, simulation, the run history and the checks."""
    stages.run_stages(build.con, build.config, build.out_dir, build=build)


def recordings_stage(build: stages.Build) -> None:
    """The `recordings` table from the recordings' rows."""
    dbm.create_from_frame(build.con, "recordings", pd.DataFrame(build.rows))


def warehouse_stage(build: stages.Build) -> None:
    """The `segments` and `events` tables from the manifest and the recordings' rows, and every
    per-recording table from the warehouse files of the recordings that are ok."""
    from pipeline import schema

    con, out_dir = build.con, build.out_dir
    recordings = pd.DataFrame(build.rows)
    dbm.create_from_frame(con, "segments", segments_frame(build.manifest, recordings))
    dbm.create_from_frame(con, "events", events_frame(build.manifest))
    ok = recordings.loc[recordings["status"] == "ok", "recording_id"].tolist()
    for table in PER_RECORDING_TABLES:
        paths = {results_path(out_dir, table, partition_key(r)): r for r in ok}
        files = [str(f) for f in paths if f.exists()]
        if files:
            try:
                con.execute(f'create or replace table "{table}" as select * from read_parquet(?, union_by_name = true)',
                            [files]).fetchall()
            except duckdb.Error as exc:
                raise _damaged_results(con, out_dir, paths, exc) from None
            schema.conform(con, table)
        else:
            con.execute(schema.empty_table_sql(table)).fetchall()


def _damaged_results(con: duckdb.DuckDBPyConnection, out_dir: Path, paths: dict[Path, str],
                     exc: duckdb.Error) -> PdrError:
    """The error for warehouse result files DuckDB cannot read although they looked whole: each
    file is read alone, the recordings of those that fail lose their state (the next run processes
    them again), and the message names them."""
    from pipeline.state import state_path

    bad = []
    for path, rid in paths.items():
        if not path.exists():
            continue
        try:
            con.execute("select * from read_parquet(?)", [str(path)]).fetchall()
        except duckdb.Error:
            bad.append((path, rid))
            state_path(out_dir, partition_key(rid)).unlink(missing_ok=True)
    names = ", ".join(f"{p.relative_to(out_dir)} ({r})" for p, r in bad) or "(none alone)"
    return PdrError(f"warehouse result files cannot be read: {names}: {str(exc).splitlines()[0]}; their "
                    "recordings are processed again by the next run: run again (the previous results are kept)")


def runs_stage(build: stages.Build) -> None:
    """The `runs` table (the previous runs' history plus this run) and `stage_timings` (this run's
    per-recording stages and the set stages so far)."""
    run, rows = build.run, build.rows
    if run is None or rows is None:
        raise ValueError("the runs stage needs the run's record and the recordings' rows")
    n_ok = sum(r["status"] == "ok" for r in rows)
    runs = _runs_table(run["history"], {
        "run_id": run["run_id"], "started_at": run["started_at"],
        "finished_at": dt.datetime.now(dt.timezone.utc), "config_hash": build.config.hash,
        "code_version": code_version(), "n_recordings": len(rows), "n_ok": n_ok,
        "n_failed": len(rows) - n_ok, "n_skipped": run["n_skipped"], "data_dir": run["data_dir"],
        "config_source": build.config.source, "config_json": build.config.to_json(),
        "set_inputs_key": run.get("set_inputs_key"),
    })
    dbm.create_from_frame(build.con, "runs", runs)
    timings = run["timings"] + [("set", stage, None, sec, rss) for stage, sec, rss in build.timer.records]
    dbm.create_from_frame(build.con, "stage_timings", stage_timings_frame(run["run_id"], timings))


def segments_frame(manifest: Manifest, recordings: pd.DataFrame) -> pd.DataFrame:
    """The `segments` table: the manifest's segments, or one segment covering each recording."""
    info = recordings.set_index("recording_id")
    rows = []
    for spec in manifest.recordings:
        if spec.segments:
            for s in spec.segments:
                rows.append({"recording_id": spec.recording_id, "segment_id": s.segment_id,
                             "start_s": s.start_s, "end_s": s.end_s, "label": s.label,
                             "walked_distance_m": s.walked_distance_m, "true_steps": s.true_steps,
                             "returns_to_start": s.returns_to_start if s.returns_to_start is not None
                             else spec.returns_to_start,
                             "whole_recording": False})
        else:
            r = info.loc[spec.recording_id] if spec.recording_id in info.index else None
            if isinstance(r, pd.DataFrame):
                r = r.iloc[0]
            t0 = r["t_first_s"] if r is not None and pd.notna(r["t_first_s"]) else None
            dur = r["duration_s"] if r is not None and pd.notna(r["duration_s"]) else None
            rows.append({"recording_id": spec.recording_id, "segment_id": "all",
                         "start_s": t0, "end_s": (t0 + dur) if t0 is not None and dur is not None else None,
                         "label": spec.activity, "walked_distance_m": spec.walked_distance_m,
                         "true_steps": spec.true_steps, "returns_to_start": spec.returns_to_start,
                         "whole_recording": True})
    df = pd.DataFrame(rows, columns=["recording_id", "segment_id", "start_s", "end_s", "label",
                                     "walked_distance_m", "true_steps", "returns_to_start", "whole_recording"])
    return df.astype({"start_s": "float64", "end_s": "float64", "walked_distance_m": "float64",
                      "true_steps": "Int64", "label": "object", "returns_to_start": "boolean"})


def events_frame(manifest: Manifest) -> pd.DataFrame:
    rows = [{"recording_id": s.recording_id, "t_s": t, "kind": "step"} for s in manifest.recordings for t in s.events_t_s]
    return pd.DataFrame(rows, columns=["recording_id", "t_s", "kind"]).astype({"t_s": "float64"})


# ---------------------------------------------------------------------------------------------
# Reports
# ---------------------------------------------------------------------------------------------

#: report pages in the order they are linked from run.md: (file name, module).
REPORT_PAGES = (
    ("run.md", "pipeline.report.run"),
    ("steps.md", "pipeline.report.steps"),
    ("pdr.md", "pipeline.report.pdr"),
    ("allan.md", "pipeline.report.allan"),
    ("simulate.md", "pipeline.report.simulate"),
    ("classify.md", "pipeline.report.classify"),
)


#: Pages rendered in the run's process also when there are page workers, their figures
#: (``pipeline.report.common.draw_apart``) drawn in those workers: the Allan page draws two
#: figures per static recording, more than every other page together, one after the other.
FIGURES_APART = frozenset({"allan.md"})


@dataclass
class Reports:
    """The pages written, and the pages that could not be rendered: (page, error)."""
    written: list[Path] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)


def write_reports(con: duckdb.DuckDBPyConnection, out_dir: Path, progress: _Progress | None = None,
                  reuse: bool = False, pool: cf.Executor | None = None,
                  digests: dict[str, str] | None = None) -> Reports:
    """Render every report page from the results database into OUT/*.md (and OUT/figures).

    A page that cannot be rendered (its module fails to import or ``render`` raises) is not
    written, and a stale copy of it from an earlier run is removed; it is returned in
    ``failed`` with the error, and the callers exit 1. The other pages are still written.
    ``progress`` shows the page being rendered. run.md is rendered last. With ``reuse``, a page
    whose tables and files are unchanged since it was rendered is left as it is
    (:mod:`pipeline.page_cache`). With a process ``pool`` the pages other than run.md and
    :data:`FIGURES_APART` are rendered in it, beside each other (:func:`render_page_apart`); those
    are rendered here, first, with their figures drawn in it; the pages are still written, and
    their keys stored, here. ``digests`` (table -> page_cache.table_digest)
    holds the digests known of this database's tables; those taken here are added to it. When
    every page is written, the figures and Kalibr files the pages wrote before and show no more
    (a removed recording's) are removed (:func:`pipeline.page_cache.prune_page_files`).
    """
    from pipeline import page_cache

    out = Reports()
    digests = {} if digests is None else digests  # of this database's tables, shared by the pages' keys
    pages = [p for p in REPORT_PAGES if p[0] != "run.md"] + [p for p in REPORT_PAGES if p[0] == "run.md"]
    known_files = page_cache.files_written(out_dir, [name for name, _ in REPORT_PAGES])
    todo = []
    for name, module_name in pages:
        if reuse and page_cache.unchanged(con, out_dir, name, digests):
            out.written.append(out_dir / name)
        else:
            todo.append((name, module_name))
    apart = {}
    here = [p for p in todo if p[0] in FIGURES_APART] if pool is not None else []
    if pool is not None and sum(name != "run.md" and name not in FIGURES_APART for name, _ in todo) >= 2:
        for name, module_name in todo:
            if name != "run.md" and name not in FIGURES_APART:
                page_cache.forget(out_dir, name)
                apart[name] = pool.submit(render_page_apart, str(out_dir), name, module_name)
    # the pages drawn here whose figures go to the pool first, so that those fill the workers
    todo = here + [p for p in todo if p not in here]
    rendered = 0
    for name, module_name in todo:
        if progress is not None:
            progress.stage(f"report: {name}" if name not in apart else f"report: {len(apart)} pages beside each other")
        path = out_dir / name
        written: list[str] | None = None
        before: dict[str, int] = {}
        if name in apart:
            try:
                text, tables, written, error = apart[name].result()
            except Exception as exc:  # the worker died: the page is reported like one that raised
                text, tables, written, error = None, set(), None, f"{type(exc).__name__}: {exc} (the page's worker)"
        elif (name, module_name) in here and pool is not None:  # its figures drawn in the pool, beside the pages
            page_cache.forget(out_dir, name)
            text, tables, written, error = _render_page_here(con, out_dir, module_name, pool)
        else:
            page_cache.forget(out_dir, name)
            before = page_cache.snapshot(out_dir)
            text, tables, error = _render_page(con, out_dir, module_name)
        if error is not None:  # the run's results stay; the page and the error are reported
            log.error("report page %s could not be rendered: %s", name, error)
            path.unlink(missing_ok=True)
            out.failed.append((name, error))
            continue
        assert text is not None
        out.written.append(write_page(path, text))
        page_cache.remember(con, out_dir, name, tables, before, digests, written=written)
        rendered += 1
        if rendered == 1:
            fault_point("pages")
    order = [out_dir / name for name, _ in REPORT_PAGES]
    out.written.sort(key=order.index)
    if not out.failed:
        stale = page_cache.prune_page_files(out_dir, [name for name, _ in REPORT_PAGES], known_files)
        if stale:
            log.info("removed %d figure(s)/Kalibr file(s) no page shows any more (%s%s)", len(stale),
                     ", ".join(stale[:3]), ", …" if len(stale) > 3 else "")
    return out


def _render_page(con: duckdb.DuckDBPyConnection, out_dir: Path, module_name: str,
                 pool: cf.Executor | None = None) -> tuple[str | None, set[str], str | None]:
    """(markdown, the tables it read, None) of one page, or (None, tables, the error). With a
    ``pool``, the figures the page draws with ``draw_apart`` are drawn in its workers."""
    import importlib

    from pipeline import page_cache
    from pipeline.report.common import figures_apart

    reads = page_cache.ReadLog(con)
    try:
        with figures_apart(pool):
            text = importlib.import_module(module_name).render(reads, out_dir)
        return text, reads.tables, None
    except Exception as exc:
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        return None, reads.tables, f"{type(exc).__name__}: {exc} (at {Path(frame.filename).name}:{frame.lineno})"


def _render_page_here(con: duckdb.DuckDBPyConnection, out_dir: Path, module_name: str,
                      pool: cf.Executor) -> tuple[str | None, set[str], list[str], str | None]:
    """One page rendered here, its figures in ``pool``: as :func:`render_page_apart` returns it."""
    from pipeline.report.common import recording_writes

    with recording_writes() as files:
        text, tables, error = _render_page(con, out_dir, module_name, pool)
    return text, tables, _relative(out_dir, files), error


def _relative(out_dir: Path, files: list[Path]) -> list[str]:
    out = Path(out_dir).resolve()
    return sorted({str(Path(f).resolve().relative_to(out)) for f in files})


def render_page_apart(out_dir: str, name: str, module_name: str) -> tuple[str | None, set[str], list[str], str | None]:
    """One page in a worker of the page pool: its markdown, the tables it read, the files it wrote
    (relative to OUT) and its error (None when it rendered); the caller writes the page."""
    from pipeline.report.common import recording_writes

    out = Path(out_dir)
    con = dbm.open_results(out, read_only=True)
    try:
        with recording_writes() as files:
            text, tables, error = _render_page(con, out, module_name)
        return text, tables, _relative(out, files), error
    finally:
        con.close()


def page_pool(jobs: int) -> cf.ProcessPoolExecutor | None:
    """A pool of ``jobs`` page workers (None for one job), started as pages are submitted (never
    forked from this process, whose threads may hold locks: pipeline.parallel)."""
    return worker_pool(jobs) if jobs > 1 else None


def write_page(path: Path, text: str) -> Path:
    """Write one page atomically, through a temporary name of this process alone."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:6]}")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise PdrError(f"the disk holding {path.parent} is full ({exc.strerror}): the page {path.name} "
                           f"could not be written; the results are in {path.parent / dbm.DB_NAME}; "
                           f"free some space, then `pdr-batch report {path.parent}`") from None
        raise
    return path


def stage_timings_frame(run_id: str, rows: list[Timing]) -> pd.DataFrame:
    """The `stage_timings` table: run_id, phase (`run`, `recording`, `set`), stage,
    recording_id (null outside the per-recording phase), seconds (wall clock, s), max_rss_mb (peak
    resident memory of the process that ran the stage, so far, when it ended, MB)."""
    df = pd.DataFrame(rows, columns=["phase", "stage", "recording_id", "seconds", "max_rss_mb"])
    df.insert(0, "run_id", run_id)
    return df.astype({"run_id": "object", "phase": "object", "stage": "object", "recording_id": "object",
                      "seconds": "float64", "max_rss_mb": "float64"})


#: How long (s) `pdr-batch report` waits for a run on the same OUT to finish.
REPORT_WAIT_S = 600.0


def rebuild_reports(out_dir: Path, locked: bool = False, progress: _Progress | None = None,
                    reuse: bool = False, jobs: int = 1, digests: dict[str, str] | None = None) -> Reports:
    """`pdr-batch report OUT`: re-render the pages from results.duckdb alone.

    Takes the lock of OUT (waiting up to ``REPORT_WAIT_S`` for a run to finish) unless the caller
    holds it already (``locked``), so the pages always describe the database in place. With
    ``reuse`` (a run), pages whose tables are unchanged are not drawn again. ``jobs`` > 1 renders
    the pages in that many worker processes; ``digests``: as :func:`write_reports`.
    """
    out_dir = Path(out_dir)
    if not locked:
        dbm.open_results(out_dir, read_only=True).close()  # a clear error when there is none
        dbm.claim_output_folder(out_dir)
        with dbm.run_lock(out_dir, wait_s=REPORT_WAIT_S):
            return rebuild_reports(out_dir, locked=True, progress=progress, reuse=reuse, jobs=jobs,
                                   digests=digests)
    pool = page_pool(jobs)
    try:
        con = dbm.open_results(out_dir, read_only=True)
        try:
            return write_reports(con, out_dir, progress=progress, reuse=reuse, pool=pool, digests=digests)
        finally:
            con.close()
    except BaseException:
        if pool is not None:
            stop_pool(pool)
        raise
    finally:
        if pool is not None:
            pool.shutdown(wait=True)


def simulate_only(out_dir: Path, force: bool = False) -> Path:
    """`pdr-batch simulate --out OUT`: the sensor-grade tables into OUT/results.duckdb and a report.

    An existing results database is copied, given the new tables and swapped in atomically, so the
    other tables of a previous run are kept.
    """
    from pipeline.report import simulate as simulate_report

    out_dir = Path(out_dir)
    dbm.claim_output_folder(out_dir, force)
    with dbm.run_lock(out_dir):
        dbm.write_marker(out_dir)
        final = out_dir / dbm.DB_NAME
        with dbm.building_database(out_dir) as building:
            if final.exists():
                shutil.copyfile(final, building)
            con = duckdb.connect(str(building))
            try:
                stages.run_stages(con, load_config(), out_dir, only=("simulate",))
                if dbm.scalar(con, "select count(*) from information_schema.columns where table_name = 'runs' "
                              "and column_name = 'set_inputs_key'"):
                    # its tables are no longer what the last run's set inputs give: the next run builds them
                    con.execute("update runs set set_inputs_key = null").fetchall()
                con.execute("checkpoint").fetchall()
            finally:
                con.close()
            dbm.swap_into_place(building, out_dir)
        con = dbm.open_results(out_dir, read_only=True)
        try:
            text = simulate_report.render(con, out_dir)
        finally:
            con.close()
        return write_page(out_dir / "simulate.md", text)
