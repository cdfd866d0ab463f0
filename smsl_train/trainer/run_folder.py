"""A run folder's ``config.json``: the TrainConfig and the expert clips it was trained on.

The clips are named so that a run folder still works after it is moved or copied to another
machine: each by its path relative to the run folder, its file name and the SHA-256 of its
bytes. Reading looks for each clip, in order, at its relative path, at the absolute path it had
(the only name in config.json files written before), then by name and content in the search
path (CLIP_SEARCH_PATH: the run folder, ./motions, the repository's motions/); a file is taken
only where its hash matches.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from pathlib import Path

from dataset_tools.files import InputError, write_text_atomic
from smsl_train.trainer.config import TrainConfig, from_dict, to_dict

REPO_MOTIONS = Path(__file__).resolve().parents[2] / "motions"


def clip_search_path(run_dir: Path) -> list[Path]:
    """Folders searched (recursively for the run folder) for a clip that is not where config.json says."""
    return [run_dir, Path("motions"), REPO_MOTIONS]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def clip_entry(path: str | Path, run_dir: Path) -> dict:
    """config.json's record of one clip."""
    path = Path(path).resolve()
    return {"name": path.name, "path": Path(os.path.relpath(path, run_dir.resolve())).as_posix(),
            "absolute": str(path), "sha256": file_sha256(path)}


def write_run_config(log_dir: Path, cfg: TrainConfig, motion_paths: Sequence[str | Path],
                     parent_checkpoint: str | Path | None = None, world_size: int = 1) -> Path:
    """config.json of a run: its config, its clips and the number of processes it trains with."""
    path = Path(log_dir) / "config.json"
    data = {"train": to_dict(cfg), "motions": [clip_entry(p, Path(log_dir)) for p in motion_paths],
            "world_size": world_size}
    if parent_checkpoint is not None:
        data["parent_checkpoint"] = str(Path(parent_checkpoint).resolve())
    return write_text_atomic(path, json.dumps(data, indent=1))


def read_run_config(run_dir: str | Path, need_clips: bool = True) -> tuple[TrainConfig, list[Path]]:
    """The run's TrainConfig and its clips, found as the module docstring says. A clip that is
    found nowhere raises InputError (naming it and the search path), or with ``need_clips=False``
    is left out (play and export need no clips; eval --motions brings its own)."""
    run_dir = Path(run_dir)
    path = run_dir / "config.json"
    if not path.is_file():
        raise InputError("not a training run folder (no config.json)", run_dir)
    try:
        data = json.loads(path.read_text())
        cfg = from_dict(data["train"])
        entries = data["motions"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"unreadable run config ({type(exc).__name__}: {exc})", path) from None
    except InputError as exc:
        raise InputError(exc.problem, path) from None
    clips = []
    for entry in entries:
        found = find_clip(entry, run_dir)
        if found is None and need_clips:
            name = entry if isinstance(entry, str) else entry.get("path")
            raise InputError(f"clip {name} of this run is not where the run config says, nor (same content) in "
                             f"{', '.join(str(p) for p in clip_search_path(run_dir))}; give the clips with "
                             "--motions or copy them there", path)
        if found is not None:
            clips.append(found)
    return cfg, clips


def read_run_world_size(run_dir: str | Path) -> int:
    """The number of processes a run was trained with (1 for runs from before data-parallel training)."""
    path = Path(run_dir) / "config.json"
    try:
        return int(json.loads(path.read_text()).get("world_size", 1))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"unreadable run config ({type(exc).__name__}: {exc})", path) from None


def find_clip(entry: str | dict, run_dir: Path) -> Path | None:
    """The file of one config.json clip entry, or None. An old entry (a bare path string) is
    taken where it is, else by name in the search path (it has no hash to check)."""
    if isinstance(entry, str):
        recorded = Path(entry)
        if recorded.is_file():
            return recorded
        return next((p for folder in clip_search_path(run_dir) for p in _named(folder, recorded.name, run_dir)), None)
    digest = entry.get("sha256")

    def same(p: Path) -> bool:
        return p.is_file() and (digest is None or file_sha256(p) == digest)

    for candidate in (run_dir / entry.get("path", ""), Path(entry.get("absolute", ""))):
        if candidate.name and same(candidate):
            return candidate
    for folder in clip_search_path(run_dir):
        for p in _named(folder, entry.get("name", ""), run_dir):
            if same(p):
                return p
    if digest is not None:  # renamed: any clip with the same bytes
        for folder in clip_search_path(run_dir):
            for p in sorted(_clips(folder, run_dir)):
                if same(p):
                    return p
    return None


def _clips(folder: Path, run_dir: Path):
    if not folder.is_dir():
        return iter(())
    return folder.rglob("*.mcap") if folder == run_dir else folder.glob("*.mcap")


def _named(folder: Path, name: str, run_dir: Path) -> list[Path]:
    return sorted(p for p in _clips(folder, run_dir) if p.name == name) if name else []
