"""Scripted scenes for driving tests (the helpers live in gfpas.driving.scenes)."""

from __future__ import annotations

from gfpas.driving.domains import DomainConfig
from gfpas.driving.env import DriveEnv
from gfpas.driving.scenes import clear_traffic, place

__all__ = ["clear_traffic", "make_env", "place"]


def make_env(road: str = "highway", condition: str = "sunny", **domain) -> DriveEnv:
    return DriveEnv(DomainConfig(roads=[road], conditions=[condition], **domain))
