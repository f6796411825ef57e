"""The quick no-op check of ``pdr-batch run``, answered before pandas, NumPy, DuckDB or typer load.

A run that succeeded (every recording ok, every check passed, every page rendered) ends by
recording, in ``OUT/warehouse/quick_check.json``, the key of what it read and of what it left in
OUT (:func:`record`):

- the code version (:func:`pipeline.code_version`, a digest of the package's sources), the Python
  that ran it and the ``PDR_*`` environment;
- DATA_DIR and OUT (resolved) and the configuration file given or found there (path and bytes);
- the manifest (recordings, segments and events, .csv or .xlsx: their bytes, or that they are
  missing);
- every recording's file and ``gyro_path`` file: device, inode, size, mtime, ctime and mode, and
  their content digest where the per-recording state digests the content on every run (a recording
  with a ``gyro_path``, :func:`pipeline.state.fingerprint`);
- every file below OUT but the lock and this record: type, inode, size, mtime and ctime.

``pdr-batch run`` (:func:`answer`, called by ``python -m pipeline`` and the console script before
the command line is parsed) computes the same key with the standard library alone. When it equals
the recorded one and OUT's lock is free and empty (the last run on OUT finished), it prints what a
re-run that reuses every recording prints and exits 0, writing nothing: the `runs` table gets no
row for it. Anything else (other arguments or options it does not know, a ``--scheduler``, a
changed byte or time stamp, a missing or extra file in OUT, a run in progress, killed or failed,
``--recheck``) falls through to the normal run, which checks every recording as before. Every
run, ``report`` or ``simulate`` that takes OUT's lock removes the record first (:func:`forget`),
so a run that does not finish leaves none.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import stat
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from pipeline.paths import DB_NAME, EVENTS, LOCK_NAME, RECORDINGS, SEGMENTS, default_config_path, default_out_dir
from pipeline.text import plural

#: The record of the last successful run's key, relative to OUT.
RECORD = ("warehouse", "quick_check.json")
#: Bumped when the key's layout changes (an older record then never matches).
FORMAT = 1
#: Set: the check is not tried (the fault-injection tests stop the normal run at named points).
FAULT_ENV = "PDR_BATCH_FAULT"


def record_path(out_dir: Path) -> Path:
    return Path(out_dir).joinpath(*RECORD)


def forget(out_dir: Path) -> None:
    """Remove OUT's record (called with OUT's lock held, before anything in OUT changes)."""
    try:
        record_path(out_dir).unlink(missing_ok=True)
    except OSError:
        pass  # cannot be removed: OUT's other files change, so the record no longer matches them


def _digest(path: Path) -> str:
    """SHA-256 of a file's bytes (as the per-recording state digests a recording's files)."""
    from pipeline.state import file_hash

    return file_hash(path)


def _file_state(path: Path, content: bool = False) -> list | str:
    """[device, inode, size, mtime ns, ctime ns, mode] (and the content digest with ``content``)
    of the file ``path`` points to, or why there is none."""
    try:
        st = os.stat(path)
        out: list = [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_mode]
        if content:
            out.append(_digest(path))
        return out
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"error {exc.errno}"


def _bytes_state(path: Path) -> str:
    """The digest of a small file's bytes (a manifest table, the configuration), or why there is none."""
    from pipeline.files import read_bytes  # a FIFO or device is refused, never read (it would block)

    try:
        return hashlib.sha256(read_bytes(path)).hexdigest()
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"error {exc.errno}"


def start_key(data_dir: Path, out_dir: Path, config_path: Path | None) -> dict:
    """The part of the key known before the manifest is read (taken by a run before it reads it)."""
    from pipeline import code_version

    data_dir = Path(data_dir)
    if config_path is None:
        config_path = default_config_path(data_dir)
    manifest = {}
    for name in (RECORDINGS, SEGMENTS, EVENTS):
        for suffix in (".csv", ".xlsx"):
            file = Path(name).with_suffix(suffix).name
            manifest[file] = _bytes_state(data_dir / file)
    return {
        "format": FORMAT, "code_version": code_version(), "python": [sys.executable, sys.version],
        "environment": sorted((k, v) for k, v in os.environ.items() if k.startswith("PDR_")),
        "data_dir": str(data_dir.resolve()), "out_dir": str(Path(out_dir).resolve()),
        "config": None if config_path is None else [str(Path(config_path).resolve()), _bytes_state(Path(config_path))],
        "manifest": manifest,
    }


def recording_files(files: list[tuple[str, str | None]]) -> list:
    """The state of every recording's file and gyro file (``files``: (path, gyro path or None));
    with a gyro file both contents are digested, as the recording's fingerprint does."""
    return [[path, gyro, _file_state(Path(path), content=gyro is not None),
             None if gyro is None else _file_state(Path(gyro), content=True)] for path, gyro in files]


def out_files(out_dir: Path) -> list:
    """[path relative to OUT, type, inode, size, mtime ns, ctime ns] of every file and link below
    OUT (the lock and the record left out), sorted; [] when OUT cannot be read."""
    out_dir = Path(out_dir)
    skip = {LOCK_NAME, str(Path(*RECORD))}
    found = []

    def walk(folder: str, rel: str) -> None:
        with os.scandir(folder) as entries:
            for e in entries:
                name = f"{rel}{e.name}"
                if name in skip:
                    continue
                if e.is_dir(follow_symlinks=False):
                    walk(e.path, name + "/")
                    continue
                st = e.stat(follow_symlinks=False)
                found.append([name, stat.S_IFMT(st.st_mode), st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns])

    walk(str(out_dir), "")
    return sorted(found)


def _canonical(value):
    """``value`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(value))


@contextmanager
def warnings_logged() -> Iterator[list[str]]:
    """The warnings logged (logger ``pdr-batch``) inside the block: a run whose configuration is
    warned about on every load (a renamed key) records no key, as the quick answer would not say it."""
    import logging

    found: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            found.append(record.getMessage())

    handler = _Collect(logging.WARNING)
    logger = logging.getLogger("pdr-batch")
    logger.addHandler(handler)
    try:
        yield found
    finally:
        logger.removeHandler(handler)


def record(out_dir: Path, key: dict, n_recordings: int, notes: list[str]) -> None:
    """Record the key of a run that succeeded, as its last write to OUT (its lock held).

    ``key``: :func:`start_key` with ``recordings`` (:func:`recording_files`) taken before the run
    read the recordings; ``n_recordings``: the manifest's recordings (all ok); ``notes``: the
    manifest notes the run printed. OUT's files are listed now."""
    path = record_path(out_dir)
    full = dict(key, out=out_files(out_dir))
    body = {"key": full, "n_recordings": n_recordings, "notes": list(notes)}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(body, sort_keys=True), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:  # no record: the next run is a normal one
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass


# ---------------------------------------------------------------------------------------------
# The command line's side
# ---------------------------------------------------------------------------------------------

#: `pdr-batch run` options with a value, and flags, as pipeline/cli.py declares them.
_VALUE_OPTIONS = {"--out": "out", "-o": "out", "--config": "config", "-c": "config", "--jobs": "jobs", "-j": "jobs",
                  "--scheduler": "scheduler"}
_FLAGS = {"--quiet": "quiet", "-q": "quiet", "--force": "force", "--recheck": "recheck"}


def parse_run(argv: list[str]) -> dict | None:
    """The arguments of ``run DATA_DIR [options]`` when ``argv`` is exactly that, in forms the quick
    check is sure to read as the command line does (``--opt VALUE``, ``--opt=VALUE``, ``-o VALUE``,
    each once); None for anything else."""
    if not argv or argv[0] != "run":
        return None
    out: dict = {}
    args = argv[1:]
    i = 0
    while i < len(args):
        a = args[i]
        name, value = (a.split("=", 1) + [None])[:2] if a.startswith("--") else (a, None)
        if name in _VALUE_OPTIONS:
            if value is None:
                if i + 1 >= len(args):
                    return None
                i += 1
                value = args[i]
            if not value or value.startswith("-") or _VALUE_OPTIONS[name] in out:
                return None
            out[_VALUE_OPTIONS[name]] = value
        elif name in _FLAGS and value is None:
            if _FLAGS[name] in out:
                return None
            out[_FLAGS[name]] = True
        elif not a.startswith("-") and "data_dir" not in out and a:
            out["data_dir"] = a
        else:
            return None  # --help, -qj2, --, a second DATA_DIR, ...: the command line decides
        i += 1
    if "data_dir" not in out or ("jobs" in out and not re.fullmatch(r"[0-9]+", out["jobs"])):
        return None
    return out


def summary_line(n_recordings: int, n_ok: int, n_failed: int, n_skipped: int, out_dir: Path) -> str:
    """The line `pdr-batch run` prints at the end (with the date first when stdout is not a terminal)."""
    reused = f" ({n_skipped} of the {n_ok} ok unchanged since the last run, reused)" if n_skipped else ""
    stamp = "" if sys.stdout.isatty() else time.strftime("%Y-%m-%dT%H:%M:%S%z ")  # a log file: when this run ended
    return (f"{stamp}{plural(n_recordings, 'recording')}: {n_ok} ok, {n_failed} failed{reused}; "
            f"results in {Path(out_dir) / DB_NAME}, report {Path(out_dir) / 'run.md'}")


def lock_probe(out_dir: Path) -> tuple[bool, str] | None:
    """(whether a run could take OUT's lock now, the pid the lock file names: empty once its last
    holder finished), or None when there is no lock file. Probed with a non-blocking POSIX lock,
    released at once (pipeline.db.run_lock holds it).

    Raises
    ------
    OSError
        As ``open`` for reading and writing does, but for a missing file.
    """
    import fcntl

    try:
        fh = open(Path(out_dir) / LOCK_NAME, "r+")
    except FileNotFoundError:
        return None
    with fh:
        holder = fh.read().strip()
        try:
            fcntl.lockf(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False, holder
        fcntl.lockf(fh.fileno(), fcntl.LOCK_UN)
        return True, holder


def _lock_free_and_empty(out_dir: Path) -> bool:
    """OUT's lock file exists, names no run (the last holder finished) and no process holds it."""
    try:
        probe = lock_probe(out_dir)
    except OSError:
        return False
    return probe is not None and probe[0] and not probe[1]


def unchanged_run(args: dict) -> dict | None:
    """The record of the last run on OUT when a run with ``args`` (:func:`parse_run`) would find
    nothing changed; None at any doubt."""
    if args.get("scheduler") or args.get("recheck") or os.environ.get(FAULT_ENV):
        return None
    data_dir = Path(args["data_dir"])
    out_dir = Path(args["out"]) if args.get("out") else default_out_dir(data_dir)
    path = record_path(out_dir)
    try:
        before = os.stat(path)
        body = json.loads(path.read_text(encoding="utf-8"))
        recorded = body["key"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(recorded, dict) or recorded.get("format") != FORMAT or not _lock_free_and_empty(out_dir):
        return None
    config = Path(args["config"]) if args.get("config") else None
    now = start_key(data_dir, out_dir, config)
    if any(_canonical(now[k]) != recorded.get(k) for k in now):
        return None
    files = [(str(r[0]), None if r[1] is None else str(r[1])) for r in recorded.get("recordings", [])]
    if not files or _canonical(recording_files(files)) != recorded["recordings"]:
        return None
    try:
        if _canonical(out_files(out_dir)) != recorded.get("out"):
            return None
    except OSError:
        return None
    try:  # no run took OUT while it was being compared
        after = os.stat(path)
    except OSError:
        return None
    if (before.st_ino, before.st_mtime_ns) != (after.st_ino, after.st_mtime_ns) or not _lock_free_and_empty(out_dir):
        return None
    return dict(body, out_dir=out_dir)


def answer(argv: list[str]) -> int | None:
    """Answer ``pdr-batch ARGV`` without the command line's libraries when that is certain to give
    what the full command gives: ``--version``, and a ``run`` that would find nothing changed
    (:func:`unchanged_run`). Returns the exit code, or None: the command line runs as usual."""
    if argv == ["--version"]:
        from pipeline import code_version

        print(f"pdr-batch {code_version()}")
        return 0
    args = parse_run(argv)
    if args is None:
        return None
    last = unchanged_run(args)
    if last is None:
        return None
    n = int(last["n_recordings"])
    print(summary_line(n, n, 0, n, last["out_dir"]), flush=True)
    for note in last.get("notes", []):
        print(f"  {note}", file=sys.stderr)
    return 0
