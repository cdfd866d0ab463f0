"""The README's five-minute tour, run as written on a tiny run, so the README cannot drift from the code.

The commands come from the README itself: the fenced block after the `<!-- tour` marker. Each
line is split and its globs expanded as a shell does, and runs through the function that
pyproject.toml's [project.scripts] names for its tool (what the installed `smsl-dataset` and
`smsl-train` call), in this process (one torch import, not one per line), in a scratch folder that
holds the repository's `motions/`. Only the sizes change: options appended to a command win over
the same options earlier on its line (argparse keeps the last value), which makes the run tiny.
"""

from __future__ import annotations

import contextlib
import glob
import importlib
import io
import json
import re
import shlex
import tomllib

from conftest import REPO

# Appended to the README's commands (prefix -> options): a few environments and iterations, short
# evaluation rollouts, a small short video.
TINY = {
    "smsl-train train": ["--num-envs", "16", "--iterations", "2", "--time-limit", "0"],
    "smsl-train eval": ["--agents", "2", "--steps", "60", "--switch-step", "30", "--dtw-agents", "2",
                        "--dtw-steps", "40"],
    "smsl-train play": ["--schedule", "quadruped:0.3:0.2,biped:0.2:0.2", "--width", "96", "--height", "64"],
}


def tour_commands() -> list[str]:
    """The command lines of the README's tour block, comments and blank lines left out."""
    text = (REPO / "README.md").read_text()
    match = re.search(r"<!-- tour\b.*?-->\s*```sh\n(.*?)```", text, re.S)
    assert match, "README.md has no tour block (a ```sh block after '<!-- tour ... -->')"
    lines = [line.strip() for line in match.group(1).splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def tiny(command: str) -> str:
    for prefix, extra in TINY.items():
        if command.startswith(prefix + " "):
            return command + " " + " ".join(extra)
    return command


def test_the_tour_is_the_whole_chain():
    verbs = [" ".join(c.split()[:2]) for c in tour_commands()]
    assert verbs[0] == "smsl-dataset keyframes"
    for verb in ("smsl-dataset validate", "smsl-train train", "smsl-train eval", "smsl-train export"):
        assert verb in verbs


def entry_point(tool: str):
    """The function that the installed console script `tool` calls (pyproject.toml)."""
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    module, function = scripts[tool].split(":")
    return getattr(importlib.import_module(module), function)


def shell_words(command: str) -> list[str]:
    """The words of a command line, globs expanded (sorted, as bash does; a glob that matches
    nothing stays as it is)."""
    words = []
    for word in shlex.split(command):
        matches = sorted(glob.glob(word)) if any(c in word for c in "*?[") else []
        words += matches or [word]
    return words


def test_readme_tour_runs_on_a_tiny_run(tmp_path, monkeypatch):
    (tmp_path / "motions").symlink_to(REPO / "motions")
    monkeypatch.chdir(tmp_path)
    printed = {}
    for command in tour_commands():
        tool, *argv = shell_words(tiny(command))
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = entry_point(tool)(argv)
        assert rc == 0, f"{command}\n{out.getvalue()[-2000:]}\n{err.getvalue()[-3000:]}"
        printed[" ".join(command.split()[:2])] = out.getvalue()

    tour = tmp_path / "tour"
    # What the README says the tour gives.
    for clip in sorted((REPO / "motions").glob("*.mcap")):
        assert (tour / "motions" / clip.name).read_bytes() == clip.read_bytes()
    assert printed["smsl-dataset validate"].count("clean (0 errors, 0 warnings") == 3
    assert (tour / "trot_forward.png").stat().st_size > 0
    assert (tour / "run" / "config.json").is_file() and list((tour / "run").glob("model_*.pt"))
    report = json.loads((tour / "eval" / "report.json").read_text())
    assert report and (tour / "eval" / "report.md").is_file()
    exported = tour / "run" / "exported"
    assert {"policy.onnx", "policy.pt", "policy.json"} <= {p.name for p in exported.iterdir()}
    assert json.loads((exported / "policy.json").read_text())["joint_names"][0] == "FL_HFE"
    assert (tour / "play.mp4").stat().st_size > 0
