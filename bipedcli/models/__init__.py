"""Physics models (no I/O): the planar 5-link biped family and the SLIP template family.

Public API::

    from bipedcli.models import five_link, slip, slipsl, vslipsl

Names are resolved lazily so that importing one model family does not build the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "five_link": "bipedcli.models.biped",
    "FiveLinkModel": "bipedcli.models.biped",
    "slip": "bipedcli.models.slip_family",
    "slipsl": "bipedcli.models.slip_family",
    "vslipsl": "bipedcli.models.slip_family",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bipedcli.models' has no attribute {name!r}")
