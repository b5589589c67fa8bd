"""Environments behind one interface (reset, perceive, act, step); see base.World.

WORLDS maps the names a scenario's :world may use to their constructors.
"""

from __future__ import annotations

from pug.worlds.base import World, WorldEvent
from pug.worlds.gym import GymWorld  # imports gymnasium only when one is built (extra pug[gym])
from pug.worlds.process import ProcessWorld
from pug.worlds.rover2d import Rover2D

WORLDS = {"rover2d": Rover2D, "process": ProcessWorld, "gym": GymWorld}

__all__ = ["WORLDS", "World", "WorldEvent", "Rover2D", "ProcessWorld", "GymWorld"]
