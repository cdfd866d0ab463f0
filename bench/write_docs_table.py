"""Write the figures of a `make bench` run, with the machine and the date, into docs/benchmarks.md.

`make bench` saves each script's output as <folder>/<script>.txt; this reads every figure line
(`name: value unit (reference: ..., ratio R)`) from them and replaces the table between the
`<!-- bench-table:start -->` and `<!-- bench-table:end -->` markers of the page. Other lines
(progress, setup) are left out. The dated sections below the markers are the hand-kept record.

    python bench/write_docs_table.py runs/bench docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import sys
import time
from importlib import metadata
from pathlib import Path

START, END = "<!-- bench-table:start -->", "<!-- bench-table:end -->"
FIGURE = re.compile(r"^(?P<name>[\w.-]+): (?P<value>[\d,.]+ [\w/%]+) \(reference: (?P<reference>.+)\)$")


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what platform knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions() -> str:
    found = []
    for package in ("mujoco", "torch", "rsl-rl-lib"):
        try:
            found.append(f"{package} {metadata.version(package)}")
        except metadata.PackageNotFoundError:
            pass
    return ", ".join([f"Python {platform.python_version()}", *found])


def figures(folder: Path) -> list[tuple[str, str, str, str]]:
    """(script, figure name, value, reference) of every figure line, scripts in name order."""
    rows = []
    for path in sorted(folder.glob("bench_*.txt")):
        for line in path.read_text().splitlines():
            match = FIGURE.match(line.strip())
            if match:
                rows.append((path.stem + ".py", match["name"], match["value"], match["reference"]))
    return rows


def table(rows: list[tuple[str, str, str, str]], when: str) -> str:
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    lines = [
        f"Written by `make bench` on {when}: {cpu_model()}, {os.cpu_count()} logical CPUs, {versions()}; "
        f"load average at the end {load} (1, 5, 15 min).",
        "",
        "| script | figure | value | reference, ratio |",
        "|---|---|---|---|",
    ]
    lines += [f"| `{script}` | `{name}` | {value} | {reference} |" for script, name, value, reference in rows]
    return "\n".join(lines)


def replace_table(page: str, new_table: str) -> str:
    if page.count(START) != 1 or page.count(END) != 1 or page.index(START) > page.index(END):
        raise ValueError(f"the page needs one {START} ... {END} pair")
    head, rest = page.split(START)
    _, tail = rest.split(END)
    return f"{head}{START}\n{new_table}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="folder of bench_*.txt outputs")
    parser.add_argument("page", type=Path, help="the Markdown page with the table markers")
    args = parser.parse_args(argv)
    rows = figures(args.folder)
    if not rows:
        print(f"write_docs_table: error: {args.folder}: no figure lines in bench_*.txt", file=sys.stderr)
        return 2
    try:
        page = replace_table(args.page.read_text(), table(rows, time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())))
    except (OSError, ValueError) as exc:
        print(f"write_docs_table: error: {args.page}: {exc}", file=sys.stderr)
        return 2
    args.page.write_text(page)
    print(f"write_docs_table: {len(rows)} figures into {args.page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
