"""Environments behind one interface (reset, perceive, act, step; see base.World), and
the one registry of them.

WORLDS maps the names a scenario's :world may use to a `WorldInfo`: calling it builds
the world (``WORLDS["rover2d"](scenario, kb)``), and it declares the entity types and
attributes the world perceives and needs (pug/worlds/entities.py), which `pug check`
holds scenarios to. A world's declaration lives beside its code.
"""

from __future__ import annotations

from pug.worlds import gym, process, rover2d
from pug.worlds.base import World, WorldEvent
from pug.worlds.entities import Attribute, EntityType, WorldInfo
from pug.worlds.gym import GymWorld  # imports gymnasium only when one is built (extra pug[gym])
from pug.worlds.process import ProcessWorld
from pug.worlds.rover2d import Rover2D

WORLDS: dict[str, WorldInfo] = {w.name: w for w in (rover2d.WORLD, process.WORLD, gym.WORLD)}

__all__ = [
    "WORLDS",
    "Attribute",
    "EntityType",
    "WorldInfo",
    "World",
    "WorldEvent",
    "Rover2D",
    "ProcessWorld",
    "GymWorld",
]
