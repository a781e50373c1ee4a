"""Where libraries and schema files live: user library, shipped reference library, schemas."""

from __future__ import annotations

import os
from pathlib import Path

import bipedcli

#: Name of the small JSON file that marks a folder as a bipedcli library.
ROOT_FILE = "bipedcli-library.json"
#: Sub-folder holding one immutable HDF5 file per entry.
ENTRIES_DIR = "entries"
#: Sub-folder of advisory per-key lock files used by ``get_or_compute``.
LOCKS_DIR = "locks"
#: Rebuildable cache of entry summaries (never the source of truth).
INDEX_FILE = ".index.json"
#: Prefix of temporary files; readers ignore every name starting with ".".
TMP_PREFIX = ".tmp."
#: Sub-folder of the user library with the sweeps' per-run outcome records (a cache,
#: :mod:`bipedcli.analysis.outcomes`; ``library gc --outcomes`` empties it).
OUTCOMES_DIR = "outcomes"
#: Age [s] after which a temporary outcome record is a dead writer's (a record is written and
#: renamed in milliseconds).
STALE_OUTCOME_TMP_S = 600.0


def cache_root() -> Path:
    """The user's cache folder for rebuildable files (compiled functions, the read-only
    shipped library's summaries index): ``$BIPEDCLI_CACHE``, else
    ``$XDG_CACHE_HOME/bipedcli``, else ``~/.cache/bipedcli``."""
    root = os.environ.get("BIPEDCLI_CACHE")
    if root:
        return Path(root).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "bipedcli"


def _package_dir() -> Path:
    return Path(bipedcli.__file__).resolve().parent


def default_user_library() -> Path:
    """Default user library ``$XDG_DATA_HOME/bipedcli/library`` (``~/.local/share/...``)."""
    xdg = os.environ.get("XDG_DATA_HOME", "").strip()
    base = Path(xdg) if xdg else Path.home() / ".local" / "share"
    return base / "bipedcli" / "library"


def user_library_path(path: Path | str | None = None) -> Path:
    """Resolve the user library: ``path``, else ``BIPEDCLI_LIBRARY``, else the default.

    The CLI passes its ``--library`` option as ``path``; the core never reads CLI state.

    Parameters
    ----------
    path : Path or str, optional
        Explicit library folder.
    """
    if path is not None:
        return Path(path).expanduser()
    env = os.environ.get("BIPEDCLI_LIBRARY", "").strip()
    if env:
        return Path(env).expanduser()
    return default_user_library()


def shipped_library_path() -> Path | None:
    """Folder of the shipped, read-only reference library, or ``None`` if there is none.

    ``BIPEDCLI_SHIPPED_LIBRARY`` overrides the location (an empty value disables the layer);
    otherwise the repository ``library/`` folder (editable install) or the
    ``bipedcli/_shipped_library`` folder of a wheel is used.
    """
    if "BIPEDCLI_SHIPPED_LIBRARY" in os.environ:
        value = os.environ["BIPEDCLI_SHIPPED_LIBRARY"].strip()
        return Path(value).expanduser() if value else None
    pkg = _package_dir()
    for cand in (pkg / "_shipped_library", pkg.parent / "library"):
        if cand.is_dir():
            return cand
    return None


def schemas_dir() -> Path:
    """Folder with the machine-readable schemas (``schemas/`` or ``bipedcli/_schemas``)."""
    pkg = _package_dir()
    for cand in (pkg / "_schemas", pkg.parent / "schemas"):
        if (cand / "v1").is_dir():
            return cand
    raise FileNotFoundError(f"bipedcli schema files not found next to {pkg}")
