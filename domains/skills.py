"""Skill scripts (paper Eq. 6-7, 24): Sigma = (Sigma_1..Sigma_n), Sigma_i = <A, T, P1, P2, S>.

The JSON form is `pad.skill-script/1`, validated against
`domains/schemas/skill-script.schema.json` and then checked for meaning (known actions, the
tool an action needs, composites cp1.. created in order before they are used). Unknown keys
are kept (`extra`) and written back unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from domains.errors import SkillScriptError
from domains.files import write_atomic
from domains.se3 import euler_to_matrix, is_rigid
from domains.state import RIGID_TOL, AssemblyState
from domains.vocabulary import TOOL_FOR_ACTION, composite_index, is_composite

FORMAT = "pad.skill-script/1"
SCHEMA_PATH = Path(__file__).resolve().parent / "schemas" / "skill-script.schema.json"
#: Largest disagreement (mm, degrees) allowed between `matrix` and its derived views.
DERIVED_TOL = 1e-6

_STEP_KEYS = ("action", "tool", "part", "reference", "result", "state", "confidence")
_STATE_KEYS = ("matrix", "translation_mm", "euler_deg")
_TOP_KEYS = ("format", "objects", "steps", "meta")


@dataclass(frozen=True, eq=False)
class Skill:
    """One step Sigma_i: `action` with `tool` (None: bare gripper) on `part` relative to `reference`.

    result: the assembled part it creates (cp<i>); state: pose of `part` in `reference`'s frame
    after the action; confidence: recognition confidences ("action", "part", "tool": [0, 1] or
    None); extra / state_extra: unknown JSON keys of the step / of its state, kept verbatim.
    """

    action: str
    tool: str | None
    part: str
    reference: str
    result: str
    state: AssemblyState
    confidence: Mapping[str, float | None] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    state_extra: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The step as a JSON object."""
        state = self.state.to_json()
        state.update(self.state_extra)
        out: dict[str, Any] = {
            "action": self.action,
            "tool": self.tool,
            "part": self.part,
            "reference": self.reference,
            "result": self.result,
            "state": state,
            "confidence": dict(self.confidence),
        }
        out.update(self.extra)
        return out


@dataclass(frozen=True, eq=False)
class SkillScript:
    """A demonstration: its steps in order, the objects involved (id -> kind), free `meta`."""

    steps: Sequence[Skill]  # stored as a tuple
    objects: Mapping[str, str] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", tuple(self.steps))  # frozen: accept any sequence

    # --- queries ----------------------------------------------------------------------------

    def parts(self) -> list[str]:
        """Single parts (not composites), in order of first mention (objects, then steps)."""
        seen: dict[str, None] = {k: None for k, v in self.objects.items() if v == "part"}
        for s in self.steps:
            for name in (s.reference, s.part):
                if not is_composite(name):
                    seen.setdefault(name, None)
        return list(seen)

    def tools(self) -> list[str]:
        """Tools, in order of first mention (objects, then steps)."""
        seen: dict[str, None] = {k: None for k, v in self.objects.items() if v == "tool"}
        for s in self.steps:
            if s.tool is not None:
                seen.setdefault(s.tool, None)
        return list(seen)

    def composites(self) -> dict[str, int]:
        """Assembled part -> index of the step that creates it."""
        return {s.result: i for i, s in enumerate(self.steps)}

    def base_of(self, name: str) -> str:
        """The single part whose frame `name` has (a composite has its first part's frame)."""
        created = self.composites()
        seen = set()
        while name in created:
            if name in seen:
                raise SkillScriptError(f"composite '{name}' refers to itself")
            seen.add(name)
            step = self.steps[created[name]]
            name = step.reference
        return name

    def step_for(self, action: str, part: str, reference: str | None = None) -> Skill:
        """The last step doing `action` on `part` (and `reference`, if given)."""
        for s in reversed(self.steps):
            if s.action == action and s.part == part and (reference is None or s.reference == reference):
                return s
        known = ", ".join(f"({s.action} {s.part} {s.reference})" for s in self.steps)
        raise SkillScriptError(f"no step ({action} {part} {reference or '*'}); known: {known}")

    # --- JSON -------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """The script as a JSON-able dict (`pad.skill-script/1`)."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "objects": dict(self.objects),
            "steps": [s.to_json() for s in self.steps],
            "meta": dict(self.meta),
        }
        out.update(self.extra)
        return out

    def dumps(self) -> str:
        """The script as JSON text (2-space indent, number lists on one line, trailing newline)."""
        return _pretty(self.to_json(), 0) + "\n"

    @classmethod
    def from_json(cls, data: Mapping[str, Any] | str | bytes, *, source: str = "<string>") -> SkillScript:
        """Validate and read a script from a JSON dict or text; SkillScriptError `source: error: ...`."""
        if isinstance(data, (str, bytes)):
            data = _loads(data, source)
        return _parse(data, source)


def read_skill_script(path: str | Path) -> SkillScript:
    """Read and validate a skill-script JSON file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SkillScriptError(f"{p}: error: no such file") from None
    except IsADirectoryError:
        raise SkillScriptError(f"{p}: error: is a folder, not a JSON file") from None
    except OSError as e:
        raise SkillScriptError(f"{p}: error: cannot read: {e.strerror}") from None
    return SkillScript.from_json(raw, source=str(p))


def write_skill_script(path: str | Path, script: SkillScript) -> Path:
    """Write `script` as JSON atomically; returns the path."""
    return write_atomic(path, script.dumps())


# ---------------------------------------------------------------------------------------------


def _pretty(v: Any, level: int) -> str:
    """Deterministic JSON: objects one key per line, lists of scalars (matrix rows) on one line."""
    pad, inner = "  " * level, "  " * (level + 1)
    if isinstance(v, Mapping):
        if not v:
            return "{}"
        items = [f"{inner}{json.dumps(str(k))}: {_pretty(x, level + 1)}" for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(v, (list, tuple)):
        if not v:
            return "[]"
        if all(not isinstance(x, (Mapping, list, tuple)) for x in v):
            return "[" + ", ".join(json.dumps(x) for x in v) + "]"
        if all(isinstance(x, (list, tuple)) and all(not isinstance(y, (Mapping, list, tuple)) for y in x) for x in v):
            return "[" + ", ".join(_pretty(x, level + 1) for x in v) + "]"
        return "[\n" + ",\n".join(inner + _pretty(x, level + 1) for x in v) + "\n" + pad + "]"
    return json.dumps(v)


@cache
def _validator() -> jsonschema.protocols.Validator:
    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def _loads(data: str | bytes, source: str) -> Any:
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError:
            raise SkillScriptError(f"{source}: error: not a UTF-8 text file") from None
    if not data.strip():
        raise SkillScriptError(f"{source}: error: empty file")
    try:
        return json.loads(data)
    except json.JSONDecodeError as e:
        raise SkillScriptError(
            f"{source}: error: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}"
        ) from None


def _where(path: Sequence[Any]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def _schema_message(err: jsonschema.ValidationError) -> str:
    while err.parent is not None and err.parent.validator == "oneOf":
        err = err.parent  # "null or ..." reads better than the branch that failed last
    path = list(err.absolute_path)
    where = _where(path)
    field_name = next((p for p in reversed(path) if isinstance(p, str)), "value")
    if len(path) >= 2 and path[-2] == "objects":
        field_name = "kind"
    if err.validator == "enum" and isinstance(err.validator_value, list):
        known = ", ".join(str(v) for v in err.validator_value)
        return f"{where}: unknown {field_name} {err.instance!r}; known: {known}"
    if err.validator == "const":
        return f"{where}: expected {err.validator_value!r}; got {err.instance!r}"
    if "matrix" in path and err.validator in ("minItems", "maxItems"):
        return f"{where}: expected a 4x4 matrix (4 rows of 4 numbers); got {err.instance!r}"
    if err.validator == "pattern" or (err.validator == "propertyNames"):
        hint = "assembled parts are named cp1, cp2, ... by step" if field_name == "result" else (
            "lower-case letters, digits, '-', '_', starting with a letter")
        return f"{where}: {err.instance!r} is not a valid name ({hint})"
    if err.validator == "oneOf":
        if field_name == "tool":
            return f"{where}: expected null or a tool name; got {err.instance!r}"
        if field_name in ("action", "part", "tool") and "confidence" in path:
            return f"{where}: expected null or a number in [0, 1]; got {err.instance!r}"
        if err.context:
            return f"{where}: {jsonschema.exceptions.best_match(err.context).message}"
    return f"{where}: {err.message}"


def _non_finite(v: Any, path: list[Any]) -> list[Any] | None:
    """Path of the first NaN/Infinity in a JSON value (json.loads accepts them), or None."""
    if isinstance(v, float) and not math.isfinite(v):
        return path
    if isinstance(v, Mapping):
        items: Any = v.items()
    elif isinstance(v, list):
        items = enumerate(v)
    else:
        return None
    for k, x in items:
        found = _non_finite(x, path + [k])
        if found is not None:
            return found
    return None


def _fail(source: str, msg: str) -> SkillScriptError:
    return SkillScriptError(f"{source}: error: {msg}")


def _parse(data: Any, source: str) -> SkillScript:
    if not isinstance(data, Mapping):
        raise _fail(source, f"expected a JSON object with format {FORMAT!r}; got {type(data).__name__}")
    bad = _non_finite(data, [])
    if bad is not None:
        raise _fail(source, f"{_where(bad)}: not a finite number (NaN and Infinity are not allowed)")
    errors = sorted(_validator().iter_errors(data), key=lambda e: (list(map(str, e.absolute_path)), e.validator))
    if errors:
        # jsonschema's best_match picks the most relevant error of several.
        raise _fail(source, _schema_message(jsonschema.exceptions.best_match(errors)))
    objects: dict[str, str] = dict(data["objects"])
    steps: list[Skill] = []
    created: dict[str, int] = {}
    for i, raw in enumerate(data["steps"]):
        steps.append(_step(raw, i, objects, created, source))
        created[steps[-1].result] = i
    extra = {k: v for k, v in data.items() if k not in _TOP_KEYS}
    return SkillScript(tuple(steps), objects, dict(data.get("meta", {})), extra)


def _step(raw: Mapping[str, Any], i: int, objects: Mapping[str, str], created: Mapping[str, int], source: str) -> Skill:
    at = f"steps[{i}]"
    action = raw["action"]
    tool = raw["tool"]
    needs = TOOL_FOR_ACTION[action]
    if needs is None and tool is not None:
        raise _fail(source, f"{at}.tool: '{action}' takes no tool (null); got '{tool}'")
    if needs is not None and tool is None:
        raise _fail(source, f"{at}.tool: '{action}' needs a tool (e.g. '{needs}'); got null")
    if tool is not None and objects and tool not in objects:
        known = ", ".join(k for k, v in objects.items() if v == "tool") or "none"
        raise _fail(source, f"{at}.tool: unknown tool '{tool}'; known: {known}")
    if tool is not None and objects.get(tool, "tool") != "tool":
        raise _fail(source, f"{at}.tool: '{tool}' is declared a {objects[tool]} in objects, not a tool")
    for key in ("part", "reference"):
        name = raw[key]
        if is_composite(name):
            if name not in created:
                raise _fail(
                    source, f"{at}.{key}: '{name}' is not created by an earlier step; created so far: "
                    + (", ".join(created) or "none")
                )
        elif objects and name not in objects:
            known = ", ".join(k for k, v in objects.items() if v == "part")
            raise _fail(source, f"{at}.{key}: unknown part '{name}'; known: {known}")
        elif objects.get(name, "part") == "tool":
            raise _fail(source, f"{at}.{key}: '{name}' is a tool, not a part")
    if raw["part"] == raw["reference"]:
        raise _fail(source, f"{at}: part and reference are both '{raw['part']}'")
    result = raw["result"]
    if composite_index(result) != i + 1:
        raise _fail(source, f"{at}.result: expected 'cp{i + 1}' (assembled parts are numbered by step); got '{result}'")
    state = _state(raw["state"], f"{at}.state", source)
    conf = dict(raw.get("confidence", {}))
    extra = {k: v for k, v in raw.items() if k not in _STEP_KEYS}
    state_extra = {k: v for k, v in raw["state"].items() if k not in _STATE_KEYS}
    return Skill(action, tool, raw["part"], raw["reference"], result, state, conf, extra, state_extra)


def _state(raw: Mapping[str, Any], at: str, source: str) -> AssemblyState:
    M = np.asarray(raw["matrix"], dtype=np.float64)
    if not np.all(np.isfinite(M)):
        raise _fail(source, f"{at}.matrix: contains a non-finite number")
    if not is_rigid(M, RIGID_TOL):
        raise _fail(
            source, f"{at}.matrix: not a rigid transform (rotation must be orthonormal with det +1, last row 0 0 0 1)"
        )
    state = AssemblyState(M)
    if "translation_mm" in raw:
        given = np.asarray(raw["translation_mm"], dtype=np.float64)
        derived = np.asarray(state.translation_mm)
        if float(np.max(np.abs(given - derived))) > DERIVED_TOL:
            raise _fail(
                source,
                f"{at}.translation_mm: {list(given)} disagrees with matrix (which gives "
                f"{[round(float(x), 6) for x in derived]}); matrix is the truth, translation_mm is derived",
            )
    if "euler_deg" in raw:
        given = np.asarray(raw["euler_deg"], dtype=np.float64)
        derived = np.asarray(state.euler_deg)
        diff = (given - derived + 180.0) % 360.0 - 180.0
        if float(np.max(np.abs(diff))) > DERIVED_TOL:
            # In gimbal lock several angle triples are the same rotation: compare rotations.
            R = euler_to_matrix(*(math.radians(float(a)) for a in given))
            if float(np.max(np.abs(R - state.rotation))) > DERIVED_TOL:
                raise _fail(
                    source,
                    f"{at}.euler_deg: {list(given)} disagrees with matrix (which gives "
                    f"{[round(float(x), 6) for x in derived]}); matrix is the truth, euler_deg is derived",
                )
    return state
