"""Helpers shared by the report pages: escaping, tables, figure set-up."""
from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd

_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-!|<>~])")


def md_escape(value: object) -> str:
    """Escape a value taken from the data so it renders as literal text in markdown.

    Backslash-escapes markdown punctuation, replaces newlines by spaces and HTML-escapes ``&``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    text = str(value).replace("&", "&amp;").replace("\r", " ").replace("\n", " ")
    return _MD_SPECIAL.sub(r"\\\1", text)


def fmt(value: object, digits: int = 3) -> str:
    """Format a number for a table cell (significant digits), text escaped, missing as an en dash."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int,)) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        return f"{value:.{digits}g}"
    try:
        import numpy as np

        if isinstance(value, np.integer):
            return str(int(value))
        if isinstance(value, np.floating):
            return fmt(float(value), digits)
    except ImportError:  # pragma: no cover
        pass
    return md_escape(value)


def md_table(df: pd.DataFrame, digits: int = 3) -> str:
    """Render a DataFrame as a GitHub markdown table; cells escaped, numbers formatted."""
    if df.empty:
        return "_(no rows)_\n"
    header = "| " + " | ".join(md_escape(c) for c in df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    rows = ["| " + " | ".join(fmt(v, digits) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join([header, sep, *rows]) + "\n"


def figures_dir(out_dir: Path) -> Path:
    """The folder where a page writes its PNG figures (created)."""
    path = Path(out_dir) / "figures"
    path.mkdir(parents=True, exist_ok=True)
    return path


def write_figure(fig, path: Path, dpi: int = 100, **savefig_kw) -> None:
    """Lay out, write to ``path`` and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi, **savefig_kw)
    plt.close(fig)


def save_figure(fig, fig_dir: Path, name: str, alt: str, dpi: int = 100, **savefig_kw) -> str:
    """Write ``fig_dir/name`` with :func:`write_figure`; returns the figure's markdown image line.

    ``alt`` is the alt text as given (escape names from the data first with :func:`md_escape`).
    """
    write_figure(fig, Path(fig_dir) / name, dpi=dpi, **savefig_kw)
    return f"![{alt}](figures/{name})"


def safe_name(text: str) -> str:
    """A file-name-safe version of a recording id (for figure file names)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text))[:120] or "unnamed"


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
