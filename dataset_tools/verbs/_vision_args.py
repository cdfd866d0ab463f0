"""Argument helpers shared by the vision verbs (calibrate, track, triangulate)."""

from __future__ import annotations

from pathlib import Path

from dataset_tools.files import InputError


def named_paths(items: list[str], what: str) -> list[tuple[str, Path]]:
    """``NAME=PATH`` or ``PATH`` (name = file stem) -> [(name, path)], names unique."""
    out = []
    for item in items:
        name, sep, path = item.partition("=")
        if not sep:
            name, path = Path(item).stem, item
        if not name:
            raise InputError(f"{what} '{item}': empty camera name")
        out.append((name, Path(path)))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise InputError(f"{what}: camera names repeat ({', '.join(names)}); give NAME=PATH")
    return out


def grid(text: str) -> tuple[int, int]:
    """'10x7' -> (10, 7)."""
    try:
        a, b = text.lower().split("x")
        return int(a), int(b)
    except ValueError:
        raise InputError(f"board size '{text}': expected COLUMNSxROWS of squares, e.g. 10x7") from None
