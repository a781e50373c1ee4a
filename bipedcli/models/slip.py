"""Public entry of the SLIP template family: ``slip``, ``slipsl``, ``vslipsl``.

The factories live in :mod:`bipedcli.models.slip_family`; this module re-exports them for
``bipedcli.models.__init__`` (which resolves ``slip``, ``slipsl``, ``vslipsl`` from here).

Name clash: importing this submodule makes Python set the attribute ``bipedcli.models.slip``
to the *module*, shadowing the factory function of the same name. So that
``from bipedcli.models import slip; slip(...)`` works in every import order, the module object
itself is made callable and forwards to :func:`bipedcli.models.slip_family.slip`.
"""

from __future__ import annotations

import sys
import types
from typing import Any

from bipedcli.models.slip_bipedal import SLIPModel
from bipedcli.models.slip_family import presets, slip, slipsl, vslipsl
from bipedcli.models.slip_sl import SLIPSLModel, VSLIPSLModel

__all__ = ["SLIPModel", "SLIPSLModel", "VSLIPSLModel", "presets", "slip", "slipsl", "vslipsl"]


class _CallableModule(types.ModuleType):
    """Module type whose instances can be called like :func:`slip`."""

    def __call__(self, preset: str = "geyer2006", **overrides: Any) -> SLIPModel:
        return slip(preset, **overrides)


sys.modules[__name__].__class__ = _CallableModule
