"""The suite's per-file times: junit test cases grouped by file, skipped ones left out."""

import pytest

from benchmarks import suite_times

JUNIT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" tests="5" time="12.5">
  <testcase classname="tests.sim.test_env" name="test_a" time="3.0"/>
  <testcase classname="tests.sim.test_env.TestBatch" name="test_b" time="4.5"/>
  <testcase classname="tests.test_io" name="test_c" time="1.0"/>
  <testcase classname="tests.test_io" name="test_d" time="0"><skipped/></testcase>
  <testcase classname="tests.algos.test_gae" name="test_e" time="0.25"/>
</testsuite></testsuites>
"""


@pytest.fixture
def junit(tmp_path):
    path = tmp_path / "suite.xml"
    path.write_text(JUNIT)
    return path


def test_cases_are_summed_per_file_and_skipped_ones_left_out(junit):
    times = suite_times.file_times(suite_times.read_report(junit))
    assert times == {"tests/sim/test_env.py": (2, 7.5), "tests/test_io.py": (1, 1.0),
                     "tests/algos/test_gae.py": (1, 0.25)}


def test_the_table_ranks_files_and_folds_the_rest_into_one_row(junit):
    table = suite_times.markdown_table(
        suite_times.file_times(suite_times.read_report(junit)), top=1).splitlines()
    assert table[2] == "| tests/sim/test_env.py | 2 | 8 |"
    assert table[3] == "| the other 2 files | 2 | 1 |"
    assert table[4] == "| **sum over the workers** | 4 | 9 |"


def test_a_missing_report_is_named(tmp_path):
    with pytest.raises(SystemExit, match="no junit report at .*absent.xml"):
        suite_times.main([str(tmp_path / "absent.xml")])
