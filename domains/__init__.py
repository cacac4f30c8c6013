"""The centre of PAD: the PDDL 3.0 assembly domain, the parts catalogue, skill scripts.

The names below load on first use (PEP 562), so importing one light submodule such as
``domains.errors`` does not import numpy and jsonschema.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_HOME = {
    "DEFAULT_CATALOGUE": "catalogue", "Catalogue": "catalogue", "ObjectSpec": "catalogue",
    "Primitive": "catalogue", "Symmetry": "catalogue", "load_catalogue": "catalogue",
    "read_catalogue": "catalogue", "symmetry_rotations": "catalogue",
    "PadError": "errors",
    "build_problem": "problem",
    "Skill": "skills", "SkillScript": "skills", "read_skill_script": "skills", "write_skill_script": "skills",
    "AssemblyState": "state",
    "ABILITY_FOR_ACTION": "vocabulary", "ACTIONS": "vocabulary", "OBJECT_IDS": "vocabulary",
    "PART_IDS": "vocabulary", "STATE_FOR_ACTION": "vocabulary", "TOOL_FOR_ACTION": "vocabulary",
    "TOOL_IDS": "vocabulary",
}

__all__ = [
    "ABILITY_FOR_ACTION",
    "ACTIONS",
    "DEFAULT_CATALOGUE",
    "OBJECT_IDS",
    "PART_IDS",
    "STATE_FOR_ACTION",
    "TOOL_FOR_ACTION",
    "TOOL_IDS",
    "AssemblyState",
    "Catalogue",
    "ObjectSpec",
    "PadError",
    "Primitive",
    "Skill",
    "SkillScript",
    "Symmetry",
    "build_problem",
    "load_catalogue",
    "read_catalogue",
    "read_skill_script",
    "symmetry_rotations",
    "write_skill_script",
]

if TYPE_CHECKING:
    from domains.catalogue import (
        DEFAULT_CATALOGUE,
        Catalogue,
        ObjectSpec,
        Primitive,
        Symmetry,
        load_catalogue,
        read_catalogue,
        symmetry_rotations,
    )
    from domains.errors import PadError
    from domains.problem import build_problem
    from domains.skills import Skill, SkillScript, read_skill_script, write_skill_script
    from domains.state import AssemblyState
    from domains.vocabulary import (
        ABILITY_FOR_ACTION,
        ACTIONS,
        OBJECT_IDS,
        PART_IDS,
        STATE_FOR_ACTION,
        TOOL_FOR_ACTION,
        TOOL_IDS,
    )


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'domains' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"domains.{_HOME[name]}"), name)
    globals()[name] = value
    return value
