"""The one exception root of PAD and its subclasses, one per concern.

Every error carries the process exit code the CLI maps it to:
``2`` bad input or usage, ``3`` an engine failure. "No plan" or "invalid plan" are result
statuses, never exceptions.
"""

from __future__ import annotations


class PadError(Exception):
    """Root of every error PAD raises on purpose."""

    exit_code: int = 2

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class InputError(PadError):
    """A file or argument given by the user is malformed or inconsistent."""


class PDDLError(InputError):
    """A PDDL problem located in a file: rendered as ``file:line:col: error: message``.

    ``severity`` is ``"error"``; a :class:`PDDLWarning` is the same located diagnostic with
    severity ``"warning"`` (reported, never raised).
    """

    severity = "error"

    def __init__(self, message: str, *, file: str = "<string>", line: int = 1, column: int = 1) -> None:
        self.file = file
        self.line = line
        self.column = column
        self.detail = message
        super().__init__(f"{file}:{line}:{column}: {self.severity}: {message}")


class PDDLWarning(PDDLError):
    """Sloppy PDDL that VAL and Fast Downward accept: ``file:line:col: warning: message``."""

    severity = "warning"
    exit_code = 0


class PDDLSyntaxError(PDDLError):
    """The text is not well-formed PDDL."""


class PDDLSemanticError(PDDLError):
    """Well-formed PDDL that refers to something undeclared, has the wrong arity or type, ..."""


class PDDLErrors(InputError):
    """Several located PDDL errors found in one pass (each a :class:`PDDLError`)."""

    def __init__(self, errors: list[PDDLError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(e.message for e in self.errors))


class UnsupportedFeature(InputError):
    """A feature the chosen engine or component cannot handle."""


class CatalogueError(InputError):
    """The parts catalogue (objects.toml) is malformed."""


class SkillScriptError(InputError):
    """A skill-script JSON file is malformed or inconsistent."""


class CloudError(InputError):
    """A point cloud is empty, malformed, or too large."""


class DemoFolderError(InputError):
    """A demonstration folder (or a rig file, which shares its meta.json blocks) lacks a file or holds a malformed one."""


class DemoVersionError(DemoFolderError):
    """A demonstration folder written in a format version this PAD does not read."""


class BagError(InputError):
    """A ROS bag cannot be read or does not hold what was asked (topic, encoding, window)."""


class RecognitionError(PadError):
    """Object or action recognition could not run on the given input."""


class RegistrationError(PadError):
    """Point cloud registration could not run on the given input."""


class IKError(PadError):
    """Inverse kinematics was asked something it cannot do (unknown site, bad target)."""


class ExecutionError(PadError):
    """The executor was given something it cannot run (no primitive, another domain)."""


class EngineError(PadError):
    """An external engine (planner, validator, simulator) failed."""

    exit_code = 3


class BackendMissing(PadError):
    """An optional backend is not installed; the message says how to install it."""

    exit_code = 3
