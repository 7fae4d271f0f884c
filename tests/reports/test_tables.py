"""Tables of a recognition report."""

import pandas as pd


def test_angle_table_counts_misses_per_line_of_sight_bin():
    from reports.tables import angle_table

    outcomes = pd.DataFrame({
        "method": ["a"] * 5 + ["b"] * 5,
        "los_angle_deg": [0.0, 10.0, 30.0, 60.0, 90.0] * 2,
        "hit": [False, False, True, True, False, True, True, False, True, True]})
    table = angle_table(outcomes).set_index("method")
    # 0 falls in the first bin (include_lowest) and 90 in the last.
    assert table.loc["a"].tolist() == ["2 / 2", "0 / 1", "1 / 2"]
    assert table.loc["b"].tolist() == ["0 / 2", "1 / 1", "0 / 2"]
    assert list(table.index) == ["a", "b"]


HOSTILE = ["a|b", "two\nlines", "<script>alert(1)</script>", "x_y & 50% $#{}~^\\",
           '=HYPERLINK("http://evil","x")', "+1+2", "@SUM(A1)", "-x"]


def test_names_cannot_break_a_markdown_table_or_carry_markup():
    from reports.html import md_tables
    from reports.tables import to_markdown

    table = pd.DataFrame({"method": HOSTILE, "misses": range(len(HOSTILE))})
    text = to_markdown(table)
    lines = text.strip().splitlines()
    assert len(lines) == 2 + len(HOSTILE)  # no row split by a newline
    assert all(line.count("|") - line.count("\\|") == 3 for line in lines)
    assert "<script" not in text and "&lt;script>" in text
    (header, rows), = md_tables(text)  # the HTML page reads the names back intact
    assert header == ["method", "misses"]
    assert [r[0] for r in rows] == [" ".join(h.split()) for h in HOSTILE]


def test_names_are_escaped_for_latex():
    from reports.tables import to_latex

    text = to_latex(pd.DataFrame({"method": ["x_y & 50% $#{}~^\\"], "n": [1]}))
    row = next(line for line in text.splitlines() if line.startswith("x"))
    assert row.startswith(r"x\_y \& 50\% \$\#\{\}\textasciitilde{}\textasciicircum{}"
                          r"\textbackslash{} & 1")


def test_csv_cells_that_a_spreadsheet_would_run_are_neutralised():
    from reports.tables import csv_safe

    out = csv_safe(pd.DataFrame({"method": HOSTILE, "change": ["-0.5"] * len(HOSTILE),
                                 "n": range(len(HOSTILE))}))
    assert out.loc[4, "method"] == '\'=HYPERLINK("http://evil","x")'
    assert [out.loc[i, "method"][0] for i in (4, 5, 6, 7)] == ["'"] * 4
    assert out.loc[0, "method"] == "a|b" and (out["change"] == "-0.5").all()  # numbers stay
