"""Gymnasium both ways (extra pug[gym]; docs/api.md).

- `ScenarioEnv(path, scenario=None)`: a pug scenario as a `gymnasium.Env`, for any
  policy that speaks Gymnasium. Observation: a Box of every numeric attribute the agent
  perceives, in a fixed order (`observation_names`); action: a Box of the declared
  controls of the scenario's entities, each within its `:max` (`action_names`); reward:
  the sum of the motives' utilities in the state reached; terminated when every goal's
  veracity reaches the threshold (or the world can go on no more: out of fuel);
  truncated at `:max-cycles` steps.
- The other way, pug as the agent in a Gymnasium env, is the `gym` world
  (pug.worlds.gym): a scenario with `:world gym` maps observation elements to entity
  attributes and control attributes to action elements. `env_world(kb, env)` builds
  that world around an env you built yourself (wrapped, or not registered).

pug's worlds are deterministic, so an episode depends on nothing but its actions (and,
for a family, on the seed its instance is drawn from);
`reset(seed=...)` seeds `np_random` as Gymnasium requires, and a `:world gym` scenario
passes the seed on to the env it drives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

try:
    import gymnasium
except ImportError as exc:  # an optional extra: say how to get it
    raise ImportError("pug.gym needs gymnasium: pip install 'pug[gym]'") from exc

from pug.agent import DEFAULT_MAX_CYCLES, DEFAULT_THRESHOLD
from pug.api import _pick_scenario, load
from pug.beliefs import Inference
from pug.errors import PugError
from pug.resources import resolve
from pug.session import world_for
from pug.state import goal_of

__all__ = ["ScenarioEnv", "env_world", "ENV_ID"]

#: gymnasium.make(ENV_ID, path="approach") builds a ScenarioEnv (registered on import)
ENV_ID = "pug/Scenario-v0"


def env_world(kb, env: gymnasium.Env, scenario: str | None = None, *, seed: int | None = None):
    """The gym world driving `env`, mapped by a `:world gym` scenario's entities (its
    (gym ...) entity may then leave out ^env); `seed` replaces its ^seed. For
    pug.Agent(kb, scenario, world=...)."""
    from pug.worlds.gym import GymWorld

    return GymWorld(_pick_scenario(kb, scenario), kb, env=env, seed=seed)


class ScenarioEnv(gymnasium.Env):
    """A pug scenario as a Gymnasium environment.

    path      a scenario file, or the name of a bundled one ("approach"); or a family
              file: then each reset(seed) draws the family's instance for that seed
              (as pug sweep's instance k), a new start every episode
    scenario  the scenario's (or family's) name when the file holds several
    kb        extra knowledge files (e.g. for concepts the motives use)
    """

    metadata = {"render_modes": []}

    def __init__(self, path: str | Path, scenario: str | None = None, *, kb=()) -> None:
        super().__init__()
        self.path = Path(resolve(str(path), "scenarios"))
        self.kb = load(self.path, *kb)
        self.sampler = None  # a family's: each reset draws an instance
        if not self.kb.scenarios and self.kb.families:
            self.sampler = _family_sampler(self.kb, scenario)
            self.scenario = self.sampler.instance(0)
        else:
            self.scenario = _pick_scenario(self.kb, scenario)
        self.inference = Inference(self.kb)
        self.goals = [goal_of(g) for g in self.scenario.goals]
        self.threshold = self.scenario.threshold if self.scenario.threshold is not None else DEFAULT_THRESHOLD
        self.max_cycles = self.scenario.max_cycles or DEFAULT_MAX_CYCLES
        self.world = world_for(self.scenario, self.kb)
        percepts = self.world.perceive()
        # every numeric attribute perceived at the start, by (type, entity id, attribute)
        self._layout = [
            (etype, row["id"], attr)
            for etype, rows in percepts.items()
            for row in rows
            for attr, value in row.items()
            if attr != "id" and _numeric(value)
        ]
        self.observation_names = [f"{ident}.{attr}" for _t, ident, attr in self._layout]
        controls = []
        for etype, rows in percepts.items():
            for row in rows:
                for (ctype, attr), control in self.kb.controls.items():
                    if ctype == etype:
                        controls.append((row["id"], attr, float(control.max)))
        if not controls:
            raise PugError(self.scenario.span, "this scenario's entities have no declared (control ...) to act with")
        self._controls = [(ident, attr) for ident, attr, _m in controls]
        self.action_names = [f"{ident}.{attr}" for ident, attr in self._controls]
        high = np.array([m for _i, _a, m in controls], dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-high, high, dtype=np.float32)
        n = len(self._layout)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.cycle = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.sampler is not None:
            # a family: the instance is a function of the seed (pug sweep's instance k)
            draw = seed if seed is not None else int(self.np_random.integers(2**31))
            self.scenario = self.sampler.instance(draw)
            self.world = world_for(self.scenario, self.kb)
        elif seed is not None and hasattr(self.world, "reseed"):
            self.world.reseed(seed)  # a gym world: the env it drives takes the seed
        self.world.reset()
        self.cycle = 0
        self.collisions = 0
        state = self.inference.infer(self.world.perceive())
        return self._observation(state.percepts), self._info(state)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action of shape {a.shape}; this env takes {self.action_space.shape} ({self.action_names})"
            )
        low, high = self.action_space.low, self.action_space.high
        self.world.act(
            {key: float(np.clip(v, lo, hi)) for key, v, lo, hi in zip(self._controls, a, low, high, strict=True)}
        )
        for event in self.world.step():
            if event.kind == "collision":
                self.collisions += 1
        self.cycle += 1
        state = self.inference.infer(self.world.perceive())
        achieved = all(g.veracity(state) >= self.threshold for g in self.goals)
        # the world can go on no more: out of fuel ends the episode, a driven env's
        # time limit only cuts it short
        cut = bool(getattr(self.world, "truncated", False))
        terminated = achieved or (self.world.out_of_fuel() and not cut)
        truncated = not terminated and (cut or self.cycle >= self.max_cycles)
        info = self._info(state)
        info["achieved"] = achieved
        return self._observation(state.percepts), float(state.utility()), terminated, truncated, info

    def _observation(self, percepts) -> np.ndarray:
        rows = {(etype, row["id"]): row for etype, rows in percepts.items() for row in rows}
        out = np.zeros(len(self._layout), dtype=np.float32)
        for k, (etype, ident, attr) in enumerate(self._layout):
            value = rows.get((etype, ident), {}).get(attr)
            out[k] = value if _numeric(value) else 0.0
        return out

    def _info(self, state) -> dict:
        return {
            "cycle": self.cycle,
            "goals": {g.text(): g.veracity(state) for g in self.goals},
            "collisions": self.collisions,
        }


def _family_sampler(kb, name: str | None):
    from pug.expr import FunctionLibrary
    from pug.families import Sampler

    if name is not None and name not in kb.families:
        raise PugError(None, f"no family '{name}' in the loaded files; known: {', '.join(kb.families)}")
    if name is None and len(kb.families) > 1:
        raise PugError(None, f"the loaded files define several families ({', '.join(kb.families)}); name one")
    family = kb.families[name] if name is not None else next(iter(kb.families.values()))
    if family.repeats:
        raise PugError(
            family.span,
            f"family {family.name} draws how many entities there are (:repeat), so its observations "
            "would change size from one episode to the next; ScenarioEnv needs a fixed set",
            source=kb.sources.get(family.span.file) if family.span else None,
        )
    return Sampler(family, FunctionLibrary(kb.functions))


def _numeric(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


if ENV_ID not in gymnasium.registry:
    # the scenario's :max-cycles truncates, so no TimeLimit wrapper is wanted
    gymnasium.register(ENV_ID, entry_point=ScenarioEnv, disable_env_checker=False)
