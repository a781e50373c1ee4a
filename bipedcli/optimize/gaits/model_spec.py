"""The 5-link model of a stored gait's canonical model spec (shared by solve and re-integration)."""

from __future__ import annotations

from typing import Any

from bipedcli.models import five_link
from bipedcli.models.biped import FiveLinkModel

#: Initial biarticular parameters for optimized springs (mid-range of what the thesis found).
BA_GUESS = {"kappa_bar": 50.0, "r": 2.0}


def build_model(model_spec: dict[str, Any]) -> FiveLinkModel:
    """The 5-link model of a canonical model spec."""
    ba = None
    if model_spec["biarticular"]:
        ba = dict(model_spec["springs"] or BA_GUESS)
        ba.update(model_spec.get("rest") or {})  # spring set points (GaitSettings.spring_rest)
    return five_link(preset=model_spec["preset"], actuation=model_spec["actuation"],
                     biarticular=ba, wobbling_mass=model_spec["wobbling_mass"])
