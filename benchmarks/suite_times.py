"""The test suite's time per file, from pytest's junit report, as a markdown table.

    python -m pytest -q -n 2 --dist loadfile --junitxml=suite.xml
    python -m benchmarks.suite_times suite.xml [--top 20]

Seconds are summed over each file's tests (with xdist the workers run files side by side, so
the sum exceeds the wall time); the header names the CPU model, as CPU times differ up to 3.5x
between machines.
"""

from __future__ import annotations

import argparse
import collections
import pathlib
import xml.etree.ElementTree as ET

from benchmarks import report


def file_of(classname: str) -> str:
    """The file of a junit `classname`: "tests.sim.test_env.TestX" -> "tests/sim/test_env.py"."""
    parts = classname.split(".")
    for i, part in enumerate(parts):
        if part.startswith("test_"):
            return "/".join(parts[: i + 1]) + ".py"
    return classname


def read_report(junit_xml: str | pathlib.Path) -> ET.Element:
    """The report's `testsuite` element; a clear error where there is no report."""
    if not pathlib.Path(junit_xml).is_file():
        raise SystemExit(f"suite_times: no junit report at {junit_xml}")
    root = ET.parse(junit_xml).getroot()
    return root if root.tag == "testsuite" else root.find("testsuite")


def file_times(suite: ET.Element) -> dict[str, tuple[int, float]]:
    """{test file: (tests run, seconds summed)} of a `testsuite`; skipped tests are left out."""
    totals: dict[str, list] = collections.defaultdict(lambda: [0, 0.0])
    for case in suite.iter("testcase"):
        if case.find("skipped") is not None:
            continue
        entry = totals[file_of(case.get("classname", ""))]
        entry[0] += 1
        entry[1] += float(case.get("time", 0.0))
    return {name: (n, s) for name, (n, s) in totals.items()}


def markdown_table(times: dict[str, tuple[int, float]], top: int = 20) -> str:
    """The `top` slowest files, one row for the rest, and the sum, as a markdown table."""
    ranked = sorted(times.items(), key=lambda item: -item[1][1])
    lines = ["| file | tests | s |", "| --- | ---: | ---: |"]
    lines += [f"| {name} | {n} | {s:,.0f} |" for name, (n, s) in ranked[:top]]
    rest = ranked[top:]
    if rest:
        n_rest = sum(n for _, (n, _) in rest)
        s_rest = sum(s for _, (_, s) in rest)
        lines.append(f"| the other {len(rest)} files | {n_rest} | {s_rest:,.0f} |")
    n_all = sum(n for n, _ in times.values())
    s_all = sum(s for _, s in times.values())
    lines.append(f"| **sum over the workers** | {n_all} | {s_all:,.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("junit_xml", help="pytest's --junitxml report")
    parser.add_argument("--top", type=int, default=20, help="files listed before the rest's row")
    args = parser.parse_args(argv)
    suite = read_report(args.junit_xml)
    print(f"CPU: {report.cpu_model()}; pytest wall time {float(suite.get('time', 0.0)):,.0f} s\n")
    print(markdown_table(file_times(suite), args.top))


if __name__ == "__main__":
    main()
