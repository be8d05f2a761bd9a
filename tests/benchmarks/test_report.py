"""The benchmarks' output: rows printed as JSON lines as they come, saved only where asked."""

import fcntl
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


def test_exclusive_holds_the_files_lock_for_its_block_only(tmp_path):
    path = tmp_path / "device.lock"

    def free() -> bool:
        with open(path, "a") as other:
            try:
                fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False
            fcntl.flock(other, fcntl.LOCK_UN)
            return True

    with report.exclusive(str(path)):
        assert not free()
    assert free()
    with report.exclusive(None):
        assert free()
