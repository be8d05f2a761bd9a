"""The benchmarks' output: rows printed as JSON lines as they come, saved only where asked."""

import json

from benchmarks import report


def test_rows_print_as_json_lines_and_save_where_a_path_is_given(tmp_path, capsys):
    rows = []
    report.emit(rows, {"batch": 8, "rate": 1.5})
    report.emit(rows, {"batch": 16, "rate": None})
    assert [json.loads(line) for line in capsys.readouterr().out.splitlines()] == rows
    assert rows == [{"batch": 8, "rate": 1.5}, {"batch": 16, "rate": None}]
    report.save(rows, None)
    assert list(tmp_path.iterdir()) == []
    report.save(rows, str(tmp_path / "rows.json"))
    assert json.loads((tmp_path / "rows.json").read_text()) == rows
