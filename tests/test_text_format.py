"""Wording and number formatting of pages, `query --format markdown` and CLI messages."""
from __future__ import annotations

import math

from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.report.common import fmt, md_escape, md_table
from pipeline.text import plural


def test_plural_counts_one_and_many():
    assert plural(1, "recording") == "1 recording"
    assert plural(0, "recording") == "0 recordings"
    assert plural(2, "unlabelled session") == "2 unlabelled sessions"
    assert plural(3, "piece") == "3 pieces"
    assert plural(2, "box") == "2 boxes"
    assert plural(2, "analysis", "analyses") == "2 analyses"


def test_md_escape_leaves_identifiers_and_parentheses_readable():
    assert md_escape("recording_id") == "recording_id"
    assert md_escape("rate (Hz)") == "rate (Hz)"
    assert md_escape("0 steps detected (-100 %)") == "0 steps detected (-100 %)"
    assert md_escape("0.1.0+22ade150e88d") == "0.1.0+22ade150e88d"


def test_md_escape_still_neutralises_markup():
    assert md_escape("a|b") == r"a\|b"
    assert md_escape("*bold*") == r"\*bold\*"
    assert md_escape("_x_") == r"\_x\_"
    assert md_escape("`code`") == r"\`code\`"
    assert md_escape("[link](http://x)") == r"[link\](http://x)"
    assert md_escape("![img][ref]") == r"![img\][ref]"
    assert md_escape("[0.1, 0.2]") == "[0.1, 0.2]"
    assert md_escape("<b>") == r"\<b>"
    assert md_escape("B <= 25, > 1") == "B <= 25, > 1"
    assert md_escape("# heading") == r"\# heading"
    assert md_escape("- item") == r"\- item"
    assert md_escape("a\\b") == "a\\\\b"
    assert md_escape("x&copy;") == "x&amp;copy;"
    assert md_escape("Q&A") == "Q&A"
    assert md_escape("two\nlines") == "two lines"


def test_fmt_large_numbers_have_no_exponent():
    assert fmt(1062.4) == "1062"
    assert fmt(10000.0) == "10000"
    assert fmt(-12345.6) == "-12346"
    assert fmt(999.4) == "999"
    assert fmt(0.003283) == "0.00328"
    assert fmt(98.44) == "98.4"
    assert fmt(0.0) == "0"
    assert fmt(math.nan) == "–"
    assert fmt(2.5e-7) == "2.5e-07"   # tiny values keep the exponent: 0.00000025 is harder to read
    assert fmt(3.0e20) == "3e+20"
    assert fmt(9999.99, 4) == "10000"  # N5: rounds up to 10**digits, was "1e+04" in run.md
    assert fmt(999.96) == "1000"


def test_fmt_missing_values_of_pandas_are_a_dash():
    """N5: run.md's stage-timing rows showed an escaped "\\<NA>" for a nullable count."""
    import pandas as pd

    assert fmt(pd.NA) == "–" and fmt(pd.NaT) == "–"
    df = pd.DataFrame({"stage": ["run"], "recordings": pd.array([pd.NA], dtype="Int64")})
    assert md_table(df) == "| stage | recordings |\n|---|---|\n| run | – |\n"


def test_md_table_of_query_output_is_plain():
    import pandas as pd

    df = pd.DataFrame({"recording_id": ["synth1_walk01"], "cadence_steps": [1062.0], "rel_error": [-0.0113]})
    text = md_table(df, digits=6)
    assert "\\_" not in text
    assert "| synth1_walk01 | 1062 | -0.0113 |" in text
    signed = md_table(pd.DataFrame({"difference": ["+1.1 %", "-0.2 %"], "text": ["# not a heading", "a|b"]}))
    assert "| +1.1 % | # not a heading |" in signed and "| -0.2 % | a\\|b |" in signed


def test_help_shows_no_type_for_flags():
    runner = CliRunner()
    for args in (["--help"], ["run", "--help"], ["report", "--help"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        assert "<bool>" not in res.output, res.output
    res = runner.invoke(app, ["run", "--help"])
    assert "DATA_DIR" in res.output

