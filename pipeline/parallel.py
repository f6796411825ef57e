"""Where the per-recording tasks run: this process, a process pool, or a Dask cluster.

``run_tasks(func, args_list, jobs, scheduler, on_done)`` calls ``func(*args)`` for every entry
and reports each outcome to ``on_done(index, result, error)`` in the calling process as it
arrives (``error`` is a message when the worker itself died or the task raised; the per-recording
task never raises for a data problem). One task that kills its worker (the system's out-of-memory
killer, a crash in native code) fails alone:

- process pool: a dead worker breaks the whole pool, so the unfinished tasks are run again in a
  fresh pool; tasks unfinished at a second break run one at a time, each in a pool of its own,
  so only the one that kills its worker fails;
- Dask: the scheduler re-runs a task whose worker died on another worker and gives up after
  ``distributed.scheduler.allowed-failures`` deaths (``KilledWorker``); such tasks (a task queued
  on the dying worker counts too) are run once more one at a time, and the one that still kills
  its worker fails.

Worker processes are never forked from this process: it runs other threads (DuckDB's, the
progress bar's, a Dask client's, a test runner's), and a forked child inherits every lock one of
them held at that moment, held for ever. Two forked page workers hung so in CI, asleep on such a
lock. They come from a fork server (``forkserver``): a fresh single-threaded interpreter, started
once per run's process, that imports the workers' libraries once (:data:`WORKER_PRELOAD`) and
forks each worker from itself, so that a worker does not import them again (a spawned one spent
0.6–1.8 s of CPU doing so). Where there is no fork server (Windows) they are spawned.
:func:`worker_pool` is the one place that starts a pool.

Scheduler addresses: ``local`` or ``local:N`` start a ``distributed.LocalCluster`` of N worker
processes (N = jobs by default) for the run; anything else (``tcp://host:8786``) connects to a
running scheduler.
"""
from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import signal
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

from pipeline.errors import ConfigError, DiskFullError
from pipeline.procs import pid_alive

log = logging.getLogger("pdr-batch")

OnDone = Callable[[int, Any, "str | None"], None]

WORKER_DIED = ("the worker process died while processing this recording (killed by the system, "
               "e.g. for memory, or crashed in native code); the other recordings were processed")


def parse_scheduler(scheduler: str, jobs: int) -> tuple[str, int | str]:
    """``("local", n_workers)`` for ``local`` / ``local:N``, else ``("remote", address)``."""
    text = scheduler.strip()
    if text == "local":
        return "local", max(1, jobs)
    if text.startswith("local:"):
        n = text.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ConfigError(f"--scheduler local:N needs a number of workers >= 1, got {scheduler!r}")
        return "local", int(n)
    if "://" not in text and ":" not in text:
        raise ConfigError(f"--scheduler must be 'local', 'local:N' or a Dask scheduler address such as "
                          f"tcp://host:8786, got {scheduler!r}")
    return "remote", text


#: What the fork server imports once for every worker it forks (the per-recording stages, the
#: simulation, the report pages): the modules the workers would otherwise each import again. A
#: module here must start no thread when imported (the workers are forked from the server).
WORKER_PRELOAD = (
    "pipeline.forkserver_guard",  # first: the server dies with the run
    "pipeline.run", "pipeline.recording", "pipeline.set_stages", "pipeline.simulate",
    "pipeline.signal.preprocess", "pipeline.signal.steps", "pipeline.signal.heading", "pipeline.signal.features",
    "pipeline.signal.cadence", "pipeline.signal.allan", "pipeline.signal.allan._jit", "pipeline.signal.error_models",
    "scipy.signal", "scipy.ndimage", "scipy.linalg",
    "pipeline.report.run", "pipeline.report.steps", "pipeline.report.pdr", "pipeline.report.allan",
    "pipeline.report.simulate", "pipeline.report.classify", "pipeline.classify",
)
#: Preloaded as well when the run starts a LocalCluster, whose workers come from the same server.
DASK_PRELOAD = ("distributed",)


def start_method() -> str:
    """``forkserver`` where the system has it, else ``spawn`` (never ``fork``: see the module doc)."""
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def _context(dask: bool = False):
    method = start_method()
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        # read when this process first starts its fork server; a module that fails to import is skipped
        ctx.set_forkserver_preload(list(WORKER_PRELOAD) + (list(DASK_PRELOAD) if dask else []))
    return ctx


def start_fork_server(dask: bool = False) -> None:
    """Start this process's fork server now, if it has none (``dask``: one that preloads Dask for
    a LocalCluster's workers too): it imports the workers' libraries while this process plans the
    run, instead of when the first pool starts, and is ready for the pools of the set stages and
    the pages when the recordings ran on Dask. Nothing where there is no fork server."""
    if start_method() != "forkserver":
        return
    _context(dask)
    from multiprocessing import forkserver

    forkserver.ensure_running()  # spawns the server and returns; the server preloads on its own


def worker_pool(jobs: int) -> cf.ProcessPoolExecutor:
    """A pool of up to ``jobs`` worker processes, started from the fork server (or spawned; never
    forked from this process: see the module doc) as tasks are submitted; each exits when the run
    that started it dies, runs with this process's environment, working folder and import path as
    they are now, and logs as this process does."""
    root = logging.getLogger()
    fmt = next((h.formatter for h in root.handlers if h.formatter is not None), None)
    log_setup = (root.level, fmt._fmt if fmt else None, fmt.datefmt if fmt else None)
    # a forked worker has the fork server's environment, folder and path, of when it started
    here = (dict(os.environ), os.getcwd(), list(sys.path))
    return cf.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=_context(),
                                  initializer=_init_worker, initargs=(os.getpid(), log_setup, here))


def _init_worker(parent_pid: int, log_setup: tuple[int, str | None, str | None],
                 here: tuple[dict[str, str], str, list[str]] | None = None) -> None:
    """Worker initializer: the worker exits when the run that started it dies (even by SIGKILL);
    it takes the run's environment, working folder and import path (``here``), and its log lines
    look like the run's (``log_setup``: the root logger's level, format, date format).

    On Linux the kernel sends SIGKILL on the death of the worker's parent (``prctl(PR_SET_PDEATHSIG)``):
    the run, or the fork server, which exits when the run does. A watchdog thread that polls the
    parent and the run's pid covers the other systems.
    """
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    anchor = os.getppid()  # the run (spawned) or the fork server
    if not pid_alive(parent_pid):  # the run died before the kernel was told
        os._exit(1)
    if here is not None:
        env, cwd, path = here
        os.environ.clear()
        os.environ.update(env)
        try:
            os.chdir(cwd)
        except OSError:
            pass
        sys.path[:] = path
    # the run's SIGTERM handler (pipeline.cli) is the run's, not its workers': they stop by default
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    level, fmt, datefmt = log_setup
    if fmt is not None:
        logging.basicConfig(level=level, format=fmt, datefmt=datefmt, stream=sys.stderr)
    # Ctrl-C reaches the terminal's whole process group: the run stops its workers itself
    # (_stopped_on_interrupt), so a worker does not die on its own with a traceback on stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != anchor or not pid_alive(parent_pid):
                os._exit(1)

    threading.Thread(target=watch, name="pdr-batch-parent-watchdog", daemon=True).start()


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Stop a process pool now: its queued tasks are cancelled and its workers killed (a run that
    is interrupted does not wait for the recordings in progress)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # the executor keeps no public list
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.kill()
    for proc in processes:
        proc.join(5)


def run_tasks(func: Callable, args_list: Sequence[tuple], jobs: int, scheduler: str | None,
              on_done: OnDone) -> None:
    """Run ``func(*args)`` for every ``args`` and report each outcome to ``on_done`` (see module doc)."""
    if not args_list:
        return
    if scheduler:
        _run_dask(func, args_list, jobs, scheduler, on_done)
    elif jobs <= 1 or len(args_list) == 1:
        for i, args in enumerate(args_list):
            on_done(i, func(*args), None)
    else:
        _run_pool(func, args_list, jobs, on_done)


def _run_pool(func: Callable, args_list: Sequence[tuple], jobs: int, on_done: OnDone) -> None:
    pending = list(range(len(args_list)))
    for attempt in (1, 2):
        if not pending:
            return
        broken: list[int] = []
        with worker_pool(min(jobs, len(pending))) as pool, _stopped_on_interrupt(pool):
            futures = {pool.submit(func, *args_list[i]): i for i in pending}
            for fut in cf.as_completed(futures):
                i = futures[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    broken.append(i)
                    continue
                except DiskFullError:  # the output disk is full: no other recording can be saved either
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
                except Exception as exc:  # the task raised (it should not): fail it alone
                    on_done(i, None, f"worker task failed: {type(exc).__name__}: {exc}")
                    continue
                on_done(i, result, None)
        if broken:
            log.warning("a worker process died; re-running %d unfinished recording(s)%s", len(broken),
                        " one at a time" if attempt == 2 else "")
        pending = sorted(broken)
    for i in pending:  # after two broken pools: one task per pool pins the one that kills its worker
        with worker_pool(1) as pool, _stopped_on_interrupt(pool):
            try:
                result = pool.submit(func, *args_list[i]).result()
            except BrokenProcessPool:
                on_done(i, None, WORKER_DIED)
                continue
            except DiskFullError:
                raise
            except Exception as exc:
                on_done(i, None, f"worker task failed: {type(exc).__name__}: {exc}")
                continue
        on_done(i, result, None)


def check_scheduler(scheduler: str, jobs: int) -> None:
    """Refuse an unusable ``--scheduler`` before any work (ConfigError saying what to change): a
    misspelt value, or Dask distributed not installed."""
    import importlib.util

    parse_scheduler(scheduler, jobs)
    if importlib.util.find_spec("distributed") is None:
        raise ConfigError("--scheduler needs Dask distributed: pip install distributed (or, in a checkout of pdr-batch, pip install '.[dask]')")


@contextmanager
def _stopped_on_interrupt(pool: cf.ProcessPoolExecutor) -> Iterator[None]:
    """Ctrl-C or SIGTERM (KeyboardInterrupt) inside the block stops the pool's workers at once."""
    try:
        yield
    except KeyboardInterrupt:
        stop_pool(pool)
        raise


def dask_client(scheduler: str, jobs: int):
    """A ``distributed.Client``: of a LocalCluster started here, or connected to ``scheduler``."""
    kind, value = parse_scheduler(scheduler, jobs)
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--scheduler needs Dask distributed: pip install distributed (or, in a checkout of pdr-batch, pip install '.[dask]')") from None
    if kind == "local":
        # The nannies of a LocalCluster log in this process (INFO per worker, a WARNING when a
        # worker is killed at close): silence_logs only reaches the workers. The HTTP server
        # starts even without a dashboard; ":0" takes a free port instead of warning that 8787,
        # the default, is taken by another run.
        dlog = logging.getLogger("distributed")
        if dlog.getEffectiveLevel() < logging.ERROR:
            dlog.setLevel(logging.ERROR)
        cluster = LocalCluster(n_workers=int(value), threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        return Client(cluster, set_as_default=False)
    try:
        return Client(str(value), timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {value}: {exc}; start one with "
                          "`dask scheduler` and workers with `dask worker ADDRESS`, or use --scheduler local") from None


def _run_dask(func: Callable, args_list: Sequence[tuple], jobs: int, scheduler: str, on_done: OnDone) -> None:
    if parse_scheduler(scheduler, jobs)[0] == "local" and start_method() == "forkserver":
        # a LocalCluster's workers come from this process's fork server, with the pipeline's
        # libraries imported (spawned, each imported them again: newuser4, 72 s against 30 s)
        import dask

        with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
            start_fork_server(dask=True)
            return _run_dask_here(func, args_list, jobs, scheduler, on_done)
    return _run_dask_here(func, args_list, jobs, scheduler, on_done)


def _run_dask_here(func: Callable, args_list: Sequence[tuple], jobs: int, scheduler: str, on_done: OnDone) -> None:
    client = dask_client(scheduler, jobs)  # first: it says what to install when distributed is missing
    from distributed import as_completed

    def outcome(fut) -> tuple[Any, str | None, bool]:
        """(result, error, killed) of a finished future, which is then released."""
        try:
            return fut.result(), None, False
        except Exception as exc:
            if type(exc).__name__ == "KilledWorker":
                return None, WORKER_DIED, True
            return None, f"worker task failed: {type(exc).__name__}: {exc}", False
        finally:
            fut.release()

    futures: dict = {}
    try:
        futures = {client.submit(func, *args, pure=False): i for i, args in enumerate(args_list)}
        killed: list[int] = []
        for fut in as_completed(list(futures), loop=client.loop):
            i = futures.pop(fut)
            result, error, was_killed = outcome(fut)
            if was_killed:
                killed.append(i)
            else:
                on_done(i, result, error)
        if killed:
            log.warning("Dask workers died; re-running %d recording(s) one at a time", len(killed))
        # A task queued on a worker that another task killed counts as suspect too: alone, it
        # either succeeds or is the one that kills its worker.
        for i in sorted(killed):
            result, error, _ = outcome(client.submit(func, *args_list[i], pure=False))
            on_done(i, result, error)
    finally:
        if futures:  # interrupted: the scheduler drops what has not started (the tasks that have
            # stop at their next stage, pipeline.run.abandoned)
            try:
                client.cancel(list(futures))
            except Exception:  # the scheduler may be gone already
                pass
        cluster = client.cluster
        client.close()
        if cluster is not None:
            cluster.close()


def stop_fork_server() -> None:
    """Stop this process's fork server, if one runs, and wait for it (the next pool starts and
    preloads another). What a process that ends does anyway; a benchmark calls it so that each
    timed run pays for its own server, as a `pdr-batch run` does, and so that the CPU time of the
    server and of the workers it forked (its children, not this process's) is counted in this
    process's ``RUSAGE_CHILDREN``."""
    from multiprocessing import forkserver

    server = getattr(forkserver, "_forkserver", None)
    stop = getattr(server, "_stop", None)  # the standard library's own (used by its tests)
    if stop is not None:
        stop()
