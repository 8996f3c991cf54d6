"""Writing a small text file atomically: through a temporary file beside it, so that a failed
write leaves any old file whole and a concurrent reader never sees a partial one."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    # The process umask can only be read by setting it; set it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text_atomically(target: Path, content: str) -> None:
    """Writes ``content`` to ``target`` (UTF-8), replacing it at once. The file gets the mode a
    plain ``open`` would give it (0666 less the umask), not ``mkstemp``'s private 0600."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(content)
            os.fchmod(f.fileno(), 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
