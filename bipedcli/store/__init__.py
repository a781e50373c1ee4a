"""The gait library: versioned, content-addressed HDF5 entries shared by every subcommand.

Layout
------
A library is a folder with a ``bipedcli-library.json`` root file (schema version) and one
immutable HDF5 file per entry, ``entries/<id>.h5``. Entries are written to a temporary file
(``entries/.tmp.*``) in the same folder, fsync'd and ``os.replace``'d into place, so
concurrent writers (``make -j8``) never corrupt each other and a killed writer leaves no
partial entry. ``.index.json`` is only a cache of summaries (``gc`` rebuilds it). The file
layout is described in ``docs/library-format.md`` and ``schemas/v1/``.

Layers
------
Reads see the *user* library (``--library``, ``BIPEDCLI_LIBRARY`` or
``$XDG_DATA_HOME/bipedcli/library``) plus the read-only *shipped* reference library (the
repository's ``library/`` folder, ``bipedcli/_shipped_library`` in a wheel, or
``BIPEDCLI_SHIPPED_LIBRARY``). Writes always go to the user library.

Ids
---
``id = sha256(canonical_json({"kind", "subkind", "spec", "algorithm_version"}))``. Canonical
JSON sorts keys, drops whitespace, rounds floats to 12 significant digits, maps ``-0.0`` to
``0.0`` and numpy types to Python ones. Only what changes the result belongs in ``spec``
(never verbosity, worker counts or output paths): keeping it out is the caller's job. Ids
can be abbreviated to a unique prefix of at least 4 hex digits.

Example
-------
>>> import numpy as np
>>> from bipedcli.store import Entry, open_library
>>> lib = open_library()                     # or open_library(Path("~/gaits"))
>>> t = np.linspace(0.0, 0.5, 51)
>>> e = Entry(kind="gait", subkind="walk", spec={"speed": 1.2, "N": 24},
...           status="ok", metrics={"cot": 0.08}, solver={"iter_count": 31},
...           tags=["family:speed"], arrays={"t": (t, "s"), "q": (np.zeros((51, 5)), "rad")})
>>> eid = lib.put(e)                         # atomic; same spec again -> same id, no error
>>> lib.get(eid[:6]).array("q").shape
(51, 5)
>>> entry, hit = lib.get_or_compute("gait", "walk", {"speed": 1.2, "N": 24}, lambda: e)
>>> hit
True

Public API
----------
open_library(path=None) -> Library
Library.put(entry, overwrite=False) -> str
Library.get(id_or_prefix) -> Entry
Library.find(kind, subkind, spec) -> Entry | None
Library.list(kind=None, subkind=None, status=None, tag=None, where=None) -> list[EntrySummary]
Library.get_or_compute(kind, subkind, spec, compute, force=False) -> tuple[Entry, bool]
Library.rm(id_or_prefix) -> str; Library.gc() -> GcReport; Library.verify(physics=False)
entry_id(kind, subkind, spec, algorithm_version=ALGORITHM_VERSION) -> str
canonical_json(value) -> str
register_check(kind, func, name=None, physics=True)   # extra checks run by verify
"""

from bipedcli.store.canonical import canonical_json, entry_id, normalize
from bipedcli.store.entry import Entry, EntrySummary
from bipedcli.store.h5io import check_file, read_entry_file
from bipedcli.store.library import GcReport, Library, open_library
from bipedcli.store.migrations import MIGRATIONS, Migration
from bipedcli.store.paths import default_user_library, shipped_library_path
from bipedcli.store.schema import SCHEMA_VERSION
from bipedcli.store.verify import Problem, VerifyReport, register_check, registered_checks

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "Entry",
    "EntrySummary",
    "GcReport",
    "Library",
    "Migration",
    "Problem",
    "VerifyReport",
    "canonical_json",
    "check_file",
    "default_user_library",
    "entry_id",
    "normalize",
    "open_library",
    "read_entry_file",
    "register_check",
    "registered_checks",
    "shipped_library_path",
]
