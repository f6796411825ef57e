"""Helpers shared by the report pages: escaping, tables, figure set-up."""
from __future__ import annotations

import hashlib
import math
import re
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

import pandas as pd

from pipeline.text import plural

# Characters that start markup anywhere in a line (code, emphasis, table cells, strikethrough); the
# others are left alone so raw pages and `query --format markdown` stay readable.
_MD_ALWAYS = re.compile(r"([\\`*|~])")
# A link or image needs "](" or "][" (or a "]:" definition): escaping that "]" is enough.
_MD_LINK = re.compile(r"\](?=[(\[:])")
# "<" starts HTML only before a letter, "/", "!" or "?" ("<= 25" stays as it is).
_MD_TAG = re.compile(r"<(?=[A-Za-z/!?])")
# "_" makes emphasis only at a word's edge (GitHub markdown ignores it inside a word: recording_id).
_MD_EDGE_UNDERSCORE = re.compile(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")
# Characters that start a block (heading, list, quote) only at the start of a line.
_MD_LINE_START = re.compile(r"^([#+\->])")
_MD_ENTITY = re.compile(r"&(?=#?[A-Za-z0-9]+;)")


def md_escape(value: object, line_start: bool = True) -> str:
    """Escape a value taken from the data so it renders as literal text in markdown.

    Only what would start markup is backslash-escaped: backslash, backtick, ``*``, ``|``, ``~``,
    a ``]`` that would close a link text (before ``(``, ``[`` or ``:``), a ``<`` that would open an
    HTML tag, an underscore at the edge of a word (not inside ``recording_id``) and a ``#``, ``+``,
    ``-`` or ``>`` that starts the text (unless ``line_start`` is false: a table cell, where they
    start nothing). Newlines become spaces; an ``&`` that would
    read as an HTML entity becomes ``&amp;``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    text = str(value).replace("\r", " ").replace("\n", " ")
    text = _MD_ENTITY.sub("&amp;", text)
    text = _MD_ALWAYS.sub(r"\\\1", text)
    text = _MD_LINK.sub(r"\\]", text)
    text = _MD_TAG.sub(r"\\<", text)
    text = _MD_EDGE_UNDERSCORE.sub(r"\\_", text)
    return _MD_LINE_START.sub(r"\\\1", text) if line_start else text


def fmt_number(value: float, digits: int = 3) -> str:
    """A number with `digits` significant digits, never in exponent form from 1e-4 up to 1e15.

    Values of 10**digits and more are rounded to whole numbers (1062.4 -> ``1062``, not
    ``1.06e+03``); smaller ones keep `digits` significant digits (0.00328, 0.0163, 98.4).
    """
    if math.isnan(value):
        return "–"
    text = f"{value:.{digits}g}"
    if value != 0 and 10.0**digits <= abs(float(text)) < 1e15:  # 9999.99 rounds up to 1e+04: whole number
        return f"{value:.0f}"
    return text


def fmt(value: object, digits: int = 3, cell: bool = False) -> str:
    """Format a number (significant digits), text escaped, missing as an en dash.

    ``cell``: the text goes into a table cell, not at the start of a line (see :func:`md_escape`).
    """
    if value is None or value is pd.NA or value is pd.NaT:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int,)) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return fmt_number(value, digits)
    try:
        import numpy as np

        if isinstance(value, np.integer):
            return str(int(value))
        if isinstance(value, np.floating):
            return fmt(float(value), digits)
    except ImportError:  # pragma: no cover
        pass
    return md_escape(value, line_start=not cell)


def md_table(df: pd.DataFrame, digits: int = 3) -> str:
    """Render a DataFrame as a GitHub markdown table; cells escaped, numbers formatted."""
    if df.empty:
        return "_(no rows)_\n"
    header = "| " + " | ".join(md_escape(c, line_start=False) for c in df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    rows = ["| " + " | ".join(fmt(v, digits, cell=True) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([header, sep, *rows]) + "\n"


#: The colours of the common motion modes in every figure (steps.md, classify.md), matplotlib names.
MODE_COLORS = {"walking": "tab:green", "running": "tab:orange", "stationary": "tab:blue"}
#: The colours of other labels, in the order of their names (none of MODE_COLORS' nor grey).
_OTHER_COLORS = ("tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def mode_colors(labels) -> dict[str, str]:
    """A colour per motion label, the same in every figure: the common modes fixed (MODE_COLORS),
    the others by their sorted position among ``labels``' others (newuser5 N16: classify.md's
    timeline drew stationary blue and walking orange, its feature figures running blue,
    stationary orange and walking green)."""
    names = sorted({str(x) for x in labels})
    others = [x for x in names if x not in MODE_COLORS]
    out = {x: MODE_COLORS[x] for x in names if x in MODE_COLORS}
    out.update({x: _OTHER_COLORS[i % len(_OTHER_COLORS)] for i, x in enumerate(others)})
    return out


def figures_dir(out_dir: Path) -> Path:
    """The folder where a page writes its PNG figures (created)."""
    path = Path(out_dir) / "figures"
    path.mkdir(parents=True, exist_ok=True)
    return path


#: The files the pages of this process wrote (figures, Kalibr files), when someone listens
#: (:func:`recording_writes`): a page rendered beside others knows its own files.
_WRITTEN: list[Path] | None = None


@contextmanager
def recording_writes() -> Iterator[list[Path]]:
    """Collect the paths :func:`write_figure` and :func:`write_file` write inside the block."""
    global _WRITTEN
    outer, _WRITTEN = _WRITTEN, []
    try:
        yield _WRITTEN
    finally:
        _WRITTEN = outer


def _wrote(path: Path) -> None:
    if _WRITTEN is not None:
        _WRITTEN.append(Path(path))


#: The pool (concurrent.futures) that :func:`draw_apart` gives figures to, and their futures, while
#: a page renders in :func:`figures_apart`.
_APART: tuple[Any, list] | None = None


@contextmanager
def figures_apart(pool) -> Iterator[None]:
    """Inside the block, :func:`draw_apart` draws its figures in the worker processes of ``pool``
    (None: here); the block ends once every figure is written (their paths are recorded as if
    written here, :func:`recording_writes`), and raises the first figure's error."""
    global _APART
    if pool is None:
        yield
        return
    outer, _APART = _APART, (pool, [])
    futures = _APART[1]
    try:
        yield
    finally:
        _APART = outer
        errors = []
        for fut in futures:
            try:
                for path in fut.result():
                    _wrote(Path(path))
            except Exception as exc:
                errors.append(exc)
        if errors:
            raise errors[0]


def draw_apart(func: Callable[..., None], *args) -> None:
    """``func(*args)``: a module-level function that draws one figure from its arguments (frames,
    paths; picklable) and writes it with :func:`write_figure`. In a pool's worker inside
    :func:`figures_apart` (the figure is the same), else here."""
    if _APART is None:
        func(*args)
        return
    pool, futures = _APART
    futures.append(pool.submit(_drawn, func, args))


def _drawn(func: Callable[..., None], args: tuple) -> list[str]:
    """What a worker runs for :func:`draw_apart`: the paths the figure wrote."""
    with recording_writes() as files:
        func(*args)
    return [str(f) for f in files]


def write_file(path: Path, text: str) -> None:
    """Write a page's text file (a Kalibr file)."""
    Path(path).write_text(text)
    _wrote(path)


def write_figure(fig, path: Path, dpi: int = 100, margins: tuple[float, float, float, float] | None = None,
                 **savefig_kw) -> None:
    """Lay out, write to ``path`` and close a matplotlib figure.

    ``margins`` (left, right, bottom, top, fractions of the figure): a fixed layout for a figure
    whose labels are known to fit, instead of ``tight_layout``, which measures every tick label
    once more before the drawing measures them again (half the CPU of a log-log figure)."""
    import matplotlib.pyplot as plt

    if margins is None:
        fig.tight_layout()
    else:
        left, right, bottom, top = margins
        fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top)
    fig.savefig(path, dpi=dpi, **savefig_kw)
    plt.close(fig)
    _wrote(path)


def save_figure(fig, fig_dir: Path, name: str, alt: str, dpi: int = 100, **savefig_kw) -> str:
    """Write ``fig_dir/name`` with :func:`write_figure`; returns the figure's markdown image line.

    ``alt`` is the alt text as given (escape names from the data first with :func:`md_escape`).
    """
    write_figure(fig, Path(fig_dir) / name, dpi=dpi, **savefig_kw)
    return f"![{alt}](figures/{name})"


def safe_name(text: str) -> str:
    """A file-name-safe version of a recording id (for figure and Kalibr file names), one per id.

    ASCII letters, digits and ``._-`` are kept; any other run of characters becomes ``_`` and the
    name is cut at 120 characters, and then a digest of the id is appended (``IMU ü`` and
    ``IMU ö`` were both ``IMU__``: the second sensor's figures and Kalibr file replaced the first's
    under both names)."""
    text = str(text)
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", text)[:120]
    if name == text and name not in ("", ".", ".."):
        return name
    return f"{name or 'unnamed'}-{hashlib.sha1(text.encode('utf-8')).hexdigest()[:8]}"


def table_exists(con, name: str) -> bool:
    """Whether the results database has a table or view called `name`."""
    q = "select count(*) from information_schema.tables where table_name = ?"
    return con.execute(q, [name]).fetchall()[0][0] > 0


def query_frame(con, sql: str) -> pd.DataFrame:
    """Run a report query. Errors propagate: a page that cannot query its table is not rendered."""
    return con.execute(sql).fetchdf()


def table_frame(con, name: str) -> pd.DataFrame:
    """Every row of a public table; an empty frame when the database has no such table."""
    if not table_exists(con, name):
        return pd.DataFrame()
    return con.execute(f'select * from "{name}"').fetchdf()


def applied_model(con, models: list[str]) -> str:
    """The classifier whose modes were applied to the unlabelled recordings: the model
    `motion_intervals` was built from, if it is among ``models`` (those with applied predictions);
    else gauss_bayes, else the first of ``models``."""
    used = (query_frame(con, "select distinct model from motion_intervals")["model"].tolist()
            if table_exists(con, "motion_intervals") else [])
    return used[0] if used and used[0] in models else ("gauss_bayes" if "gauss_bayes" in models else models[0])


def outside_classes_frame(con) -> pd.DataFrame:
    """Per recording without labels, the windows the applied classifier found unlike every trained
    class (other models' rejections drop no step, so they do not count).

    Columns recording_id, n_windows, n_outside, n_dropped (outside and rejected: no mode),
    dropped_s (s), trained (the labels trained on, comma separated); only recordings with at least
    one outside window. Empty when the database predates `window_predictions.outside_classes`.
    """
    need = ("window_predictions", "recording_labels", "window_features")
    if not all(table_exists(con, t) for t in need):
        return pd.DataFrame()
    cols = {r[0] for r in con.execute("describe window_predictions").fetchall()}
    if "outside_classes" not in cols:
        return pd.DataFrame()
    models = query_frame(con, "select distinct model from window_predictions where scheme = 'applied' "
                              "order by model")["model"].tolist()
    if not models:
        return pd.DataFrame()
    return con.execute("""
        with w as (
            select p.recording_id, p.window_start_s, any_value(p.window_end_s) as window_end_s,
                   bool_or(coalesce(p.outside_classes, false)) as outside,
                   bool_or(coalesce(p.outside_classes, false) and p.rejected) as dropped
            from window_predictions p join recording_labels l using (recording_id)
            where p.scheme = 'applied' and not l.has_labels and p.model = $model
            group by all
        ),
        trained as (
            select string_agg(distinct label, ', ' order by label) as trained
            from window_features where label is not null
        )
        select recording_id, count(*) as n_windows, count(*) filter (where outside) as n_outside,
               count(*) filter (where dropped) as n_dropped,
               coalesce(sum(window_end_s - window_start_s) filter (where dropped), 0) as dropped_s,
               any_value(trained) as trained
        from w, trained
        group by recording_id
        having count(*) filter (where outside) > 0
        order by recording_id""", {"model": applied_model(con, models)}).fetchdf()


def outside_classes_lines(con, isolated: bool = True) -> list[str]:
    """One markdown warning per recording whose motion lies outside the classes trained on.

    ``isolated = False`` leaves out recordings whose outside windows all kept their mode (short
    runs between two modes: transitions, a mixture of both; pipeline.classify.sustained_outside).
    """
    df = outside_classes_frame(con)
    lines = []
    for r in df.itertuples(index=False):
        if int(r.n_dropped) == 0:
            if isolated:
                lines.append(
                    f"- **{md_escape(r.recording_id)}**: {int(r.n_outside)} of {int(r.n_windows)} windows "
                    f"resemble none of the trained modes ({md_escape(r.trained)}), in runs too short to be a "
                    "motion of their own: transitions between two modes, probably; they keep their mode.")
            continue
        lines.append(
            f"- **{md_escape(r.recording_id)}**: {int(r.n_dropped)} of {plural(int(r.n_windows), 'window')} "
            f"({fmt(float(r.dropped_s))} s) resemble none of the motion modes the classifier was trained on "
            f"({md_escape(r.trained)}): they get no mode and their steps do not feed PDR. Label this recording "
            "(`activity` or segments), or add labelled recordings of its kind of motion.")
    return lines
