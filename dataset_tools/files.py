"""Write a file so that its target is either the old file or the whole new one, never half of it.

The project's rule (README: "temporary file in the same folder, then rename") is that bad input, an
error or Ctrl-C must not leave half-written output: the content goes to a temporary name beside the
target and ``os.replace`` moves it into place only once it is complete. The temporary lies in the
same folder so that the rename stays on one file system (and so is atomic), and is removed when the
writer fails. ``tempfile.mkstemp`` makes the temporary readable by its owner only; it gets the
mode a plain ``open`` would give (0o666 less the umask) before the rename, so output stays readable
as before.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def _umask() -> int:
    """The process umask, without changing it where Linux can tell (os.umask sets as it reads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, write: Callable[[Path], object], suffix: str = "") -> Path:
    """Call ``write(tmp)`` to write the file at a temporary path beside ``path``, then rename it onto
    ``path``. The temporary is ``.<name>.<random>.partial<suffix>``: give ``suffix`` (e.g. ".png")
    to writers that choose the format from the extension. On any exception (KeyboardInterrupt
    included) the temporary is removed, ``path`` is left as it was and the exception goes on. The
    parent folder must exist. Returns ``path``."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial" + suffix)
    tmp = Path(name)
    try:
        os.close(fd)
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see write_atomic)."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding=encoding))


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see write_atomic)."""
    return write_atomic(path, lambda tmp: tmp.write_bytes(data))
