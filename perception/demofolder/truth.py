"""``truth.json`` of a simulated demonstration folder: what really happened (never read by ``pad learn``)."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from domains.errors import DemoFolderError
from domains.files import write_atomic
from perception.demofolder._fields import FloatArray, load_json, matrix

#: The format of ``truth.json``.
TRUTH_FORMAT = "pad.demonstration-truth/1"
TRUTH = "truth.json"


@dataclass(frozen=True, eq=False)
class TruthStep:
    """What action ``step`` really did: the Eq. 24 fields, and where every member of the result sits."""

    step: int
    action: str
    tool: str | None
    part: str
    reference: str
    result: str
    state: FloatArray  # T_reference_part
    root: str
    T_turntable_root: FloatArray
    members: Mapping[str, FloatArray]  # part -> T_root_part

    def to_json(self) -> dict[str, Any]:
        return {"step": self.step, "action": self.action, "tool": self.tool, "part": self.part,
                "reference": self.reference, "result": self.result, "state": self.state.tolist(),
                "root": self.root, "T_turntable_root": self.T_turntable_root.tolist(),
                "members": {m: T.tolist() for m, T in self.members.items()}}


@dataclass(frozen=True)
class TruthSegment:
    """One demonstrated action in the skeleton stream: samples [start, end) and their times (s)."""

    start: int
    end: int
    action: str
    t_start: float
    t_end: float

    def to_json(self) -> dict[str, Any]:
        return {"start": self.start, "end": self.end, "action": self.action, "t_start": self.t_start, "t_end": self.t_end}


@dataclass(frozen=True, eq=False)
class DemoTruth:
    """``truth.json`` of a simulated folder: what really happened (for reports and tests, never learning)."""

    scenario: str
    subject: int
    seed: int
    objects: Mapping[str, tuple[str, FloatArray]]  # id -> (kind, T_turntable_obj)
    steps: tuple[TruthStep, ...]
    segments: tuple[TruthSegment, ...]
    script: Mapping[str, Any]  # the ground-truth skill script (domains.skills JSON)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": TRUTH_FORMAT, "scenario": self.scenario, "subject": self.subject, "seed": self.seed,
            "objects": {oid: {"kind": kind, "T_turntable_obj": T.tolist()} for oid, (kind, T) in self.objects.items()},
            "steps": [s.to_json() for s in self.steps],
            "segments": [s.to_json() for s in self.segments],
            "script": dict(self.script),
        }

    @classmethod
    def from_json(cls, data: Any, where: str) -> DemoTruth:
        if not isinstance(data, dict) or data.get("format") != TRUTH_FORMAT:
            raise DemoFolderError(f"{where}: not a {TRUTH_FORMAT} file")
        try:
            objects = {str(k): (str(v["kind"]), matrix(v["T_turntable_obj"], where, f"objects.{k}.T_turntable_obj"))
                       for k, v in data["objects"].items()}
            steps = tuple(TruthStep(
                int(s["step"]), str(s["action"]), s["tool"], str(s["part"]), str(s["reference"]), str(s["result"]),
                matrix(s["state"], where, "steps.state"), str(s["root"]),
                matrix(s["T_turntable_root"], where, "steps.T_turntable_root"),
                {str(m): matrix(T, where, "steps.members") for m, T in s["members"].items()}) for s in data["steps"])
            segments = tuple(TruthSegment(int(s["start"]), int(s["end"]), str(s["action"]), float(s["t_start"]),
                                          float(s["t_end"])) for s in data["segments"])
            return cls(str(data["scenario"]), int(data["subject"]), int(data["seed"]), objects, steps, segments,
                       dict(data["script"]))
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise DemoFolderError(f"{where}: malformed ({type(err).__name__}: {err})") from None




def read_truth(folder: str | os.PathLike[str]) -> DemoTruth:
    """``truth.json`` of a simulated folder (DemoFolderError if there is none)."""
    path = Path(folder) / TRUTH
    data = load_json(path, "missing (only simulated folders have one)")
    return DemoTruth.from_json(data, str(path))


def write_truth(folder: str | os.PathLike[str], truth: DemoTruth) -> Path:
    """Write ``truth.json`` (simulated folders only)."""
    return write_atomic(Path(folder) / TRUTH, json.dumps(truth.to_json(), indent=1) + "\n")
