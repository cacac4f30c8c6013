"""PAD: learning robot assembly from human demonstration."""

from domains.errors import PadError

__version__ = "0.1.0"

__all__ = ["PadError", "__version__"]
