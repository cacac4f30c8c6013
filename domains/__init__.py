"""The centre of PAD: the PDDL 3.0 assembly domain, the parts catalogue, skill scripts."""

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
