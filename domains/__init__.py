"""The centre of PAD: the PDDL 3.0 assembly domain, the parts catalogue, skill scripts."""

from domains.errors import PadError

__all__ = ["PadError"]
