"""mew: in-plane vibration of non-pneumatic mechanical elastic wheels (ring on elastic foundation)."""

from mew.errors import MewInputError, MewPhysicsError, MewWarning

__all__ = ["MewInputError", "MewPhysicsError", "MewWarning"]
__version__ = "0.1.0"
