"""The readings a 5-link closed-loop run gets when none is asked for (no imports, so the
CLI's option defaults can name them).

``DEFAULT_FALL_RULES``: the knees end on a mechanical stop at full extension (``knee-stop``,
:data:`bipedcli.simulate.walker.FALL_RULES`); ``DEFAULT_PHASE_OUTPUTS``: the phase
controller's outputs of eq. 6.17 are the four actuated joint angles (``joints``,
:data:`bipedcli.control.phase.PHASE_OUTPUTS`). Together they are the reading of chapter 6
under which its biarticular springs make the robot more robust by the thesis's own search
(docs/chapter6.md section 0). Both were ``strict`` / ``torso`` before 2026-12-22; the run
key names a reading only where it differs from those, so every stored run keeps its id.
"""

from __future__ import annotations

DEFAULT_FALL_RULES = "knee-stop"
DEFAULT_PHASE_OUTPUTS = "joints"
