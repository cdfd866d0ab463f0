"""The documentation builds with `mkdocs build --strict` (no broken link, anchor or nav entry, no
warning from the API pages), and the README's own links point at files that exist."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys

from conftest import REPO

# Relative Markdown links and images of the README: ](path) or ](path#anchor).
LINK = re.compile(r"\]\((?!https?://|mailto:|#)([^)#\s]+)(?:#[^)]*)?\)")


def test_mkdocs_strict_build_has_no_warning(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", DISABLE_MKDOCS_2_WARNING="true")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=REPO, capture_output=True, text=True, timeout=600, env=env,
    )
    warnings = [line for line in proc.stderr.splitlines() if line.startswith(("WARNING", "ERROR"))]
    assert proc.returncode == 0 and not warnings, "\n".join(warnings) or proc.stderr[-3000:]
    # Pages generated at build time: one per verb of both CLIs (none missing, none extra), and
    # the API pages from the docstrings.
    site = tmp_path / "site"
    pages = {p.name for p in (site / "verbs").iterdir() if p.is_dir()} - {"SUMMARY"}
    assert pages == cli_verb_pages()
    assert "--mapping" in (site / "verbs" / "smsl-dataset-convert" / "index.html").read_text()
    assert "Read a clip written by" in (site / "api" / "clips" / "index.html").read_text()


def cli_verb_pages() -> set[str]:
    """<prog>-<verb> of every verb that the two parsers know."""
    from dataset_tools.cli import build_parser as dataset_parser
    from smsl_train.cli import build_parser as train_parser

    names = set()
    for parser in (dataset_parser(), train_parser()):
        (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        names |= {f"{parser.prog}-{name}" for name in sub.choices}
    return names


def test_readme_links_point_at_existing_files():
    text = (REPO / "README.md").read_text()
    targets = LINK.findall(text)
    assert targets, "the README links to its guides"
    missing = [t for t in targets if not (REPO / t).exists()]
    assert not missing, missing
