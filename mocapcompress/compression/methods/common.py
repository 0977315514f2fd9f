"""Options more than one built-in compressor declares."""

from __future__ import annotations

from mocapcompress.host.hookspecs import Option

__all__ = ["COUNT_OPTION", "EPSILON_OPTION"]

COUNT_OPTION = Option(int, 0, "exact number of keys (0: the method's own stopping rule)")
EPSILON_OPTION = Option(float, 1.0, "stop when the pose-curve chord error is at this % of body height")
