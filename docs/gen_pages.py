"""Pages written at build time (mkdocs-gen-files runs this inside `mkdocs build`; nothing here is committed).

- verbs/: one page per CLI verb of `smsl-dataset` and `smsl-train`, from the argparse parsers
  themselves (`build_parser()`), so an option added to a verb shows up without a docs edit.
- api/: one page per group of docs/api/modules.toml, each module rendered by mkdocstrings from
  its docstrings.

Both directories get a SUMMARY.md, which mkdocs-literate-nav turns into their part of the nav.
"""

from __future__ import annotations

import argparse
import os
import tomllib
from pathlib import Path

import mkdocs_gen_files

DOCS = Path(__file__).resolve().parent

# argparse wraps help text to $COLUMNS: fix it so the pages do not depend on the terminal.
os.environ["COLUMNS"] = "100"

# The guide page that explains each verb (relative to docs/); verbs not listed get no link.
GUIDES = {
    "smsl-dataset robot": "robots.md",
    "smsl-dataset validate": "clips.md#checking-a-clip-smsl-dataset-validate-info-plot",
    "smsl-dataset info": "clips.md#checking-a-clip-smsl-dataset-validate-info-plot",
    "smsl-dataset plot": "clips.md#checking-a-clip-smsl-dataset-validate-info-plot",
    "smsl-dataset calibrate": "dataset/video.md",
    "smsl-dataset track": "dataset/video.md",
    "smsl-dataset triangulate": "dataset/video.md",
    "smsl-dataset convert": "dataset/robot-logs.md",
    "smsl-dataset record": "dataset/robot-logs.md#record-and-replay",
    "smsl-dataset replay": "dataset/robot-logs.md#record-and-replay",
    "smsl-dataset keyframes": "dataset/keyframes.md",
    "smsl-dataset preview": "clips.md#preview",
    "smsl-train demo": "getting-started.md#what-make-demo-does",
    "smsl-train render-env": "training-env.md",
    "smsl-train train": "trainer.md",
    "smsl-train resume": "trainer.md",
    "smsl-train play": "trainer.md",
    "smsl-train export": "trainer.md#export",
    "smsl-train reset-hold": "training-env.md",
    "smsl-train eval": "evaluation.md",
    "smsl-train experiment": "evaluation.md",
}


def verbs(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, one-line help, parser) of each verb of a CLI, in its --help order."""
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
    return [(name, helps.get(name, ""), sub) for name, sub in action.choices.items()]


def write_verb_pages() -> None:
    from dataset_tools.cli import build_parser as dataset_parser
    from smsl_train.cli import build_parser as train_parser

    index = ["# CLI verbs", "", "Every verb of the two command-line tools, generated from their parsers "
             "(the same text as `--help`).", ""]
    summary = ["* [Overview](index.md)"]
    for parser in (dataset_parser(), train_parser()):
        prog = parser.prog
        index += [f"## `{prog}`", "", parser.description or "", "", "| verb | what it does |", "|---|---|"]
        summary.append(f"* {prog}")
        for name, help_text, sub in verbs(parser):
            page = f"{prog}-{name}.md"
            guide = GUIDES.get(f"{prog} {name}")
            lines = [f"# `{prog} {name}`", "", help_text[:1].upper() + help_text[1:] + ".", ""]
            if guide:
                lines += [f"Guide: [{guide.split('#')[0].removesuffix('.md')}](../{guide}).", ""]
            lines += ["```text", sub.format_help().rstrip(), "```", ""]
            with mkdocs_gen_files.open(f"verbs/{page}", "w") as f:
                f.write("\n".join(lines))
            index.append(f"| [`{name}`]({page}) | {help_text} |")
            summary.append(f"    * [{name}]({page})")
        index.append("")
    with mkdocs_gen_files.open("verbs/index.md", "w") as f:
        f.write("\n".join(index))
    with mkdocs_gen_files.open("verbs/SUMMARY.md", "w") as f:
        f.write("\n".join(summary) + "\n")


def write_api_pages() -> None:
    groups = tomllib.loads((DOCS / "api" / "modules.toml").read_text())
    index = ["# API reference", "", "Generated from the docstrings of the public modules "
             "(the list is `docs/api/modules.toml`). Prefer the package's top-level names: "
             "`from dataset_tools import Clip, load_clip, save_clip`.", "",
             "| page | modules |", "|---|---|"]
    summary = ["* [Overview](index.md)"]
    for key, group in groups.items():
        page = f"{key}.md"
        lines = [f"# {group['title']}", "", group["intro"], ""]
        for module in group["modules"]:
            lines += [f"::: {module}", ""]
        with mkdocs_gen_files.open(f"api/{page}", "w") as f:
            f.write("\n".join(lines))
        index.append(f"| [{group['title']}]({page}) | " + ", ".join(f"`{m}`" for m in group["modules"]) + " |")
        summary.append(f"* [{group['title']}]({page})")
    with mkdocs_gen_files.open("api/index.md", "w") as f:
        f.write("\n".join(index) + "\n")
    with mkdocs_gen_files.open("api/SUMMARY.md", "w") as f:
        f.write("\n".join(summary) + "\n")


write_verb_pages()
write_api_pages()
