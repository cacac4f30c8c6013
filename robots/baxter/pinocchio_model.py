"""Pinocchio models of Baxter, built from ``baxter.xml`` (see ``robots.pinocchio_model``)."""

from __future__ import annotations

import pinocchio as pin

from robots import pinocchio_model
from robots.baxter import MJCF_PATH, load
from robots.pinocchio_model import from_urdf, unique_frame_names

__all__ = ["arm_model", "from_urdf", "model", "unique_frame_names"]


def model() -> pin.Model:
    """The full Pinocchio model of Baxter (both arms, head, fingers) with URDF velocity and effort limits."""
    return pinocchio_model.from_mjcf(MJCF_PATH)


def arm_model(arm: str) -> pin.Model:
    """The 7-DoF model of one arm ("left" or "right"): every other joint locked at the home pose."""
    return pinocchio_model.arm_model(load(), arm)
