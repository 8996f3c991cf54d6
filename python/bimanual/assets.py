"""Bundled assets (robot URDFs, scenarios, the Foxglove layout).

They are compiled into the extension module, so they work from an installed wheel. Tools that
need a file on disk (Pinocchio, MuJoCo, Foxglove) get one from :func:`path`.
"""

from __future__ import annotations

import os
from pathlib import Path

from . import _core
from ._files import write_text_atomically

__all__ = ["names", "text", "path"]


def names() -> list[str]:
    """Names of the bundled assets, e.g. ``"robots/humanoid.urdf"``."""
    return list(_core.asset_names())


def text(name: str) -> str:
    """Contents of a bundled asset."""
    return _core.asset_text(name)


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bimanual" / _core.__version__


def path(name: str, *, directory: str | os.PathLike[str] | None = None) -> Path:
    """A file holding the bundled asset ``name``.

    Written once into ``directory`` (default: ``~/.cache/bimanual/<version>/``) and rewritten
    only if its contents differ, atomically, so concurrent callers never see a partial file.
    """
    content = text(name)
    root = Path(directory) if directory is not None else _cache_dir()
    target = root / name
    try:
        if target.read_text(encoding="utf-8") == content:
            return target
    except OSError:
        pass
    target.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomically(target, content)
    return target
