"""The `pdr-batch` command line: parse arguments, call the library, turn errors into exit codes.

Exit codes: 0 success; 1 some recordings failed (the rest were processed) or problems were found;
2 unusable arguments, manifest or configuration.
"""
from __future__ import annotations

import logging
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

import typer

from pipeline.errors import ConfigError, ManifestError, PdrError
from pipeline.quick import summary_line
from pipeline.text import plural

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_show_locals=False, rich_markup_mode=None,
                  help="Batch pipeline for IMU recordings: steps, step length, PDR, Allan deviation, "
                       "motion-mode classification -> DuckDB tables and markdown reports.")
simulate_app = typer.Typer(no_args_is_help=False, invoke_without_command=True)
app.add_typer(simulate_app, name="simulate")


def _fail(message: str, code: int) -> None:
    typer.echo(f"pdr-batch: {message}", err=True)
    raise typer.Exit(code)


def _print_version(value: bool) -> None:
    if value:
        from pipeline import code_version

        typer.echo(f"pdr-batch {code_version()}")
        raise typer.Exit()


@app.callback()
def _options(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version (release + digest of the sources) and exit."),
) -> None:
    """Batch pipeline for IMU recordings."""


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


class _Terminated:
    """Set when SIGTERM arrived (truthy then)."""

    def __init__(self) -> None:
        self.received = False

    def __bool__(self) -> bool:
        return self.received


@contextmanager
def _terminate_like_interrupt() -> Iterator[_Terminated]:
    """Inside the block SIGTERM (a user's ``kill``, a scheduler's timeout, a container's stop)
    raises KeyboardInterrupt in this process, as Ctrl-C does: the run stops its workers, removes
    its half-built database and frees OUT's lock instead of dying in the middle (the default)."""
    terminated = _Terminated()

    def handler(signum, frame) -> None:
        terminated.received = True
        raise KeyboardInterrupt

    if threading.current_thread() is not threading.main_thread():  # signals go to the main thread only
        yield terminated
        return
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield terminated
    finally:
        signal.signal(signal.SIGTERM, previous)


def _setup_logging() -> None:
    tty = sys.stderr.isatty()
    # not a terminal (cron, a log file): every line carries its date, so appended runs can be told apart
    logging.basicConfig(level=logging.INFO if tty else logging.WARNING,
                        format="%(levelname)s %(message)s" if tty else "%(asctime)s %(levelname)s %(message)s",
                        datefmt="%Y-%m-%dT%H:%M:%S%z", stream=sys.stderr)


@app.command()
def run(
    data_dir: Path = typer.Argument(..., metavar="DATA_DIR", help="Folder with recordings.csv and the raw files."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default reports/<name of DATA_DIR>)."),
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="pdr-batch.toml (default DATA_DIR/pdr-batch.toml if present)."),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Worker processes (0 = all cores)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Run the per-recording work on Dask: 'local' or 'local:N' "
                                     "(a LocalCluster of N workers, default --jobs) or a scheduler address such as "
                                     "tcp://host:8786."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    force: bool = typer.Option(False, "--force", help="Write into a non-empty OUT that pdr-batch did not create "
                                                      "(its results.duckdb, *.md, figures/ are replaced)."),
    recheck: bool = typer.Option(False, "--recheck", help="Check every recording and record the run in the runs table "
                                                          "even when the quick check finds nothing changed."),
) -> None:
    """Run the whole pipeline over DATA_DIR, incrementally.

    When nothing changed since the last successful run on OUT (the same arguments, code,
    configuration, manifest and files, and OUT as that run left it), the run says so and exits
    at once, before the heavy libraries load (pipeline/quick.py); --recheck checks anyway.

    Example:

        pdr-batch run data/sample --out reports/sample
    """
    from pipeline.run import run_pipeline

    _setup_logging()
    try:
        with _terminate_like_interrupt() as terminated:
            summary = run_pipeline(data_dir, out, config, jobs, scheduler, progress=None if not quiet else False,
                                   force=force)
    except KeyboardInterrupt:
        why, signum = ("stopped by SIGTERM", signal.SIGTERM) if terminated else ("interrupted (Ctrl-C)", signal.SIGINT)
        typer.echo(f"pdr-batch run: {why}; the results of the last finished run are kept", err=True)
        raise typer.Exit(128 + signum) from None
    except (ManifestError, ConfigError) as exc:
        _fail(str(exc), 2)
    except PdrError as exc:
        _fail(str(exc), 2)
    except OSError as exc:  # a file system problem nobody anticipated: still a message, not a traceback
        _fail(_os_message(exc), 2)
    typer.echo(summary_line(summary.n_recordings, summary.n_ok, summary.n_failed, summary.n_skipped, summary.out_dir))
    for note in summary.manifest_notes:
        typer.echo(f"  {note}", err=True)
    for rid, error in summary.failures:
        typer.echo(f"  failed: {rid}: {error.splitlines()[0] if error else ''}", err=True)
    for check, n, _ in summary.broken_checks:
        typer.echo(f"  check failed: {check}: {plural(n, 'row')} (see run.md)", err=True)
    for page, error in summary.report_failures:
        typer.echo(f"  report page {page} could not be rendered: {error}", err=True)
    raise typer.Exit(1 if summary.n_failed or summary.broken_checks or summary.report_failures else 0)


@app.command()
def init(
    data_dir: Path = typer.Argument(..., metavar="DATA_DIR", help="Folder of raw recording files."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Write the manifest into this folder instead of DATA_DIR "
                                       "(a data folder you cannot or do not want to write): it gets a link 'data' to "
                                       "DATA_DIR, and you run pdr-batch on it."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing recordings.csv."),
) -> None:
    """Scan DATA_DIR and write a recordings.csv template with sniffed columns and units.

    Example:

        pdr-batch init my_recordings/

        pdr-batch init /mnt/readonly/walks --out my_walks/
    """
    from pipeline.manifest import write_recordings_csv
    from pipeline.paths import CONFIG_FILE, EVENTS, RECORDINGS, SEGMENTS
    from pipeline.sniff import draft_manifest, find_data_files, link_data_folder, output_folders

    if not data_dir.is_dir():
        _fail(f"{data_dir} is not a folder", 2)
    folder = data_dir if out is None else out  # the data folder the manifest is for
    target = folder / RECORDINGS
    if target.exists() and not force:
        _fail(f"{target} exists; use --force to overwrite it", 2)
    if out is not None:
        try:
            link = link_data_folder(data_dir, out)
        except PdrError as exc:
            _fail(str(exc), 2)
    for skipped in output_folders(folder):
        typer.echo(f"  skipped {skipped}: a pdr-batch output folder (results, not recordings)")
    files = find_data_files(folder)
    if not files:
        _fail(f"no recording files (.csv, .csv.gz, .txt, .tsv, .parquet) found in {data_dir}", 1)
    rows, left_out = draft_manifest(folder)
    for path, why in left_out:
        typer.echo(f"  left out {path}: not a sensor file? ({why}); add its row by hand if it is a recording")
    if not rows:
        _fail(f"none of the {plural(len(files), 'file')} in {data_dir} holds three accelerometer columns "
              "(see above): give the recordings' folder, or write recordings.csv by hand (README: the manifest)", 1)
    try:
        write_recordings_csv(target, rows)
    except OSError as exc:
        _fail(f"{target} cannot be written ({exc.strerror or exc}); give --out FOLDER to write the manifest into a "
              f"folder of yours, linked to {data_dir}", 2)
    via = f" (the files through the link {link} -> {data_dir})" if out is not None else ""
    typer.echo(f"wrote {target} with {plural(len(rows), 'recording')}{via}; check the guesses (see the notes column), "
               f"then run `pdr-batch check {folder}`")
    for name in (SEGMENTS, EVENTS, CONFIG_FILE):
        if out is not None and (data_dir / name).exists() and not (out / name).exists():
            typer.echo(f"  note: {data_dir / name} is read from the manifest's folder only: copy it into {out}")
    for r in rows:
        if r.get("notes"):
            typer.echo(f"  {r['recording_id']}: {r['notes']}")


@app.command()
def check(data_dir: Path = typer.Argument(..., metavar="DATA_DIR", help="Folder with recordings.csv.")) -> None:
    """Validate the manifest and read every file; print every problem; change nothing.

    Example:

        pdr-batch check data/sample
    """
    from pipeline.checks import check_data_folder

    try:
        lines, n_errors = check_data_folder(data_dir)
    except (ManifestError, ConfigError) as exc:
        _fail(str(exc), 2)
    for line in lines:
        typer.echo(line)
    raise typer.Exit(1 if n_errors else 0)


@app.command("config")
def show_config(
    data_dir: Optional[Path] = typer.Argument(None, metavar="DATA_DIR", help="Data folder whose pdr-batch.toml to apply (optional)."),
) -> None:
    """Print the effective configuration as a commented pdr-batch.toml: every parameter, its unit
    and its value (the default unless DATA_DIR/pdr-batch.toml sets it).

    Example:

        pdr-batch config my_data/ > my_data/pdr-batch.toml
    """
    from pipeline.config import load_config
    from pipeline.paths import default_config_path

    path = default_config_path(data_dir) if data_dir is not None else None
    try:
        cfg = load_config(path)
    except PdrError as exc:
        _fail(str(exc), 2)
    typer.echo(f"# pdr-batch configuration ({cfg.source}); every key may be left out to keep its default\n")
    typer.echo(cfg.to_toml(comments=True))


@app.command()
def report(out: Path = typer.Argument(..., metavar="OUT", help="Output folder of a run (holds results.duckdb).")) -> None:
    """Rebuild the markdown reports and figures from OUT/results.duckdb alone (for scheduled jobs).

    Example:

        pdr-batch report reports/sample
    """
    from pipeline.run import rebuild_reports

    _setup_logging()
    try:
        pages = rebuild_reports(out)
    except PdrError as exc:
        _fail(str(exc), 2)
    except OSError as exc:
        _fail(_os_message(exc), 2)
    typer.echo("wrote " + ", ".join(str(p) for p in pages.written))
    for page, error in pages.failed:
        typer.echo(f"pdr-batch: report page {page} could not be rendered: {error}", err=True)
    raise typer.Exit(1 if pages.failed else 0)


@app.command()
def query(
    out: Path = typer.Argument(..., metavar="OUT", help="Output folder of a run (holds results.duckdb)."),
    sql: str = typer.Argument(..., metavar="SQL", help="A read-only SQL query."),
    fmt: str = typer.Option("table", "--format", "-f", help="table, csv, json or markdown."),
) -> None:
    """Run a read-only SQL query on OUT/results.duckdb.

    Example:

        pdr-batch query reports/sample "select recording_id, status from recordings" --format csv
    """
    from pipeline.query import run_query

    try:
        text = run_query(out, sql, fmt)
    except PdrError as exc:
        _fail(str(exc), 2)
    typer.echo(text, nl=not text.endswith("\n"))


@simulate_app.callback()
def simulate(
    ctx: typer.Context,
    out: Path = typer.Option(Path("reports/simulate"), "--out", "-o", help="Output folder."),
    force: bool = typer.Option(False, "--force", help="Write into a non-empty OUT that pdr-batch did not create."),
) -> None:
    """Sensor-grade error budgets (chapter Tables 2–4, Monte Carlo) into OUT/results.duckdb.

    Example:

        pdr-batch simulate --out reports/simulate
    """
    if ctx.invoked_subcommand is not None:
        return
    from pipeline.run import simulate_only

    _setup_logging()
    try:
        path = simulate_only(out, force=force)
    except PdrError as exc:
        _fail(str(exc), 2)
    except OSError as exc:
        _fail(_os_message(exc), 2)
    typer.echo(f"wrote the sensor-grade tables into {out / 'results.duckdb'} and {path}")


@simulate_app.command("walks")
def simulate_walks(
    data_dir: Path = typer.Argument(..., metavar="DATA_DIR", help="Folder to write (raw files + manifest)."),
    n_walks: int = typer.Option(8, "--walks", help="Number of walks."),
    seed: int = typer.Option(7, "--seed", help="Random seed."),
    noise: float = typer.Option(0.05, "--noise", help="Accelerometer noise standard deviation (m/s²)."),
    n_runs: int = typer.Option(0, "--runs", help="Labelled running recordings to add."),
    n_sessions: int = typer.Option(0, "--sessions", help="Unlabelled sessions (standing, walking, running) to add."),
) -> None:
    """Write a data folder of synthetic walks with known step times and lengths.

    Example:

        pdr-batch simulate walks data/synthetic --walks 8 --runs 2 --sessions 1
    """
    from pipeline.synthetic import write_walks_folder

    try:
        write_walks_folder(data_dir, n_walks=n_walks, seed=seed, noise_std=noise, n_runs=n_runs,
                           n_sessions=n_sessions)
    except (ValueError, PdrError) as exc:
        _fail(str(exc), 2)
    extra = (f", {plural(n_runs, 'run')} and {plural(n_sessions, 'unlabelled session')}"
             if n_runs or n_sessions else "")
    typer.echo(f"wrote {plural(n_walks, 'synthetic walk')}{extra} and their manifest into {data_dir}")

