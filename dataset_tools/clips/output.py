"""Write the clips of one conversion all or nothing: each is validated before any is in place."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from dataset_tools.clips import validate
from dataset_tools.clips.clip import Clip
from dataset_tools.clips.mcap_io import save_clip
from dataset_tools.files import InputError


def write_validated_clips(
    clips: Sequence[Clip],
    targets: Sequence[Path],
    source: Path,
    force: bool = False,
    refuse: Callable[[int], str | None] | None = None,
    link_tf: bool = True,
) -> list[validate.Report]:
    """Save clip i to a temporary file beside targets[i] and validate it; when no clip has error
    findings (and ``refuse(i)``, an extra check such as quality thresholds, returns None for all),
    or with ``force``, rename every file into place. Otherwise raise InputError naming the first
    refused clip, with nothing written and no temporary file left behind."""
    temps: list[Path] = []
    reports = []
    try:
        for clip, target in zip(clips, targets, strict=True):
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(f".{target.name}.{os.getpid()}.convert.mcap")
            temps.append(tmp)
            save_clip(clip, tmp, link_tf=link_tf)
            report = validate.validate_file(tmp)
            report.path = target
            reports.append(report)
        if not force:
            for i, (target, report) in enumerate(zip(targets, reports, strict=True)):
                reason = refuse(i) if refuse is not None else None
                if reason is None and (not report.usable or report.count(validate.ERROR)):
                    ids = sorted({f.id for f in report.findings if f.severity == validate.ERROR})
                    reason = f"validation errors ({', '.join(ids)}; `smsl-dataset validate` explains the ids)"
                if reason is not None:
                    raise InputError(
                        f"{target.name} (clip {i + 1} of {len(targets)}): {reason}; nothing written "
                        "(--force writes it anyway)",
                        source,
                    )
        for tmp, target in zip(temps, targets, strict=True):
            os.replace(tmp, target)
        temps = []
    finally:
        for tmp in temps:
            tmp.unlink(missing_ok=True)
    return reports
