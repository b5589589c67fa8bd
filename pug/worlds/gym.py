"""gym: a world that drives a Gymnasium environment, so a pug agent can act in any env
with a continuous (Box) action space (docs/api.md, "pug as the agent").

The mapping is written in the scenario's own :entities, with no new form:

    (scenario balance
      :world gym
      :entities ((gym ^id ENV ^env "Pendulum-v1" ^seed 0 ^x-init 0.2 ^y-init 0.5)
                 (pendulum ^id P1 ^cos (observation 0) ^sin (observation 1)
                                  ^speed (observation 2) ^torque (action 0)))
      ...)

- The one entity of type `gym` configures the env: ^env its id (for gymnasium.make),
  ^seed the seed of its first reset (then seed + 1, ... on later resets), attributes
  named ^make-NAME keyword arguments of gymnasium.make (^make-g 9.81 -> g=9.81), and
  every other attribute a reset option with - read as _ (^x-init 0.2 -> x_init=0.2).
  It is configuration, not perceived.
- Every other entity is perceived: an attribute written `(observation K)` is element K
  of the (flattened) observation, `(action K)` is a control attribute sent as element K
  of the action vector (and perceived as its last commanded value, as in the process
  world), and any other value is a constant.

Each step the commanded controls fill the action vector (uncommanded elements 0),
clipped to the action space's bounds, and the env steps once. When the env's episode
ends (terminated or truncated) the world can go on no more: `out_of_fuel()` turns true
and `stop_reason` says which. The env's own reward is kept in `rewards` (the agent
never sees it: its values are the knowledge base's motives).
"""

from __future__ import annotations

import copy

from pug.beliefs import Percepts
from pug.errors import PugError
from pug.state import Controls
from pug.worlds.base import WorldEvent, entity_rows
from pug.worlds.entities import WorldInfo

CONFIG = "gym"
OBSERVATION, ACTION = "observation", "action"


class GymWorld:
    can_collide = False  # no geometry of its own: the console leaves the collisions row out

    def __init__(self, scenario, kb=None, *, env=None, seed: int | None = None) -> None:
        """env: an already built gymnasium.Env to drive instead of making ^env;
        seed: the first reset's seed instead of ^seed."""
        self.scenario = scenario
        self.config: dict = {}
        self.rows: list[tuple[str, dict]] = []
        for etype, attrs in entity_rows(scenario.entities):
            if etype == CONFIG:
                self.config = attrs
            else:
                self.rows.append((etype, attrs))
        if seed is not None:
            self.config["seed"] = seed
        self.observed: list[tuple[int, str, int]] = []  # (row, attribute, observation index)
        self.actions: list[tuple[object, str, int]] = []  # (entity id, attribute, action index)
        for n, (_etype, attrs) in enumerate(self.rows):
            for attr, value in attrs.items():
                ref = _reference(value)
                if ref == OBSERVATION:
                    self.observed.append((n, attr, int(value[1])))
                elif ref == ACTION:
                    self.actions.append((attrs.get("id"), attr, int(value[1])))
        self.env = env if env is not None else self._make()
        self._check_spaces()
        self.episode = 0
        self.reset()

    def _make(self):
        if "env" not in self.config:
            raise self._error('a gym world needs an entity (gym ^id ENV ^env "Pendulum-v1" ...) naming its env')
        try:
            import gymnasium
        except ImportError:
            raise self._error("the gym world needs gymnasium: pip install 'pug[gym]'") from None
        kwargs = {k[len("make-") :].replace("-", "_"): v for k, v in self.config.items() if k.startswith("make-")}
        try:
            return gymnasium.make(str(self.config["env"]), **kwargs)
        except Exception as exc:  # gymnasium's own errors: unknown id, bad keyword
            raise self._error(f"gymnasium.make({self.config['env']!r}) failed: {exc}") from None

    def _check_spaces(self) -> None:
        import numpy as np

        box = self.env.action_space
        if not hasattr(box, "low") or not np.issubdtype(box.dtype, np.floating):
            raise self._error(f"the gym world needs a continuous (Box) action space; this env has {box}")
        self.action_shape = box.shape
        self.action_low = np.asarray(box.low, dtype=np.float64).ravel()
        self.action_high = np.asarray(box.high, dtype=np.float64).ravel()
        space = self.env.observation_space
        if not hasattr(space, "low"):
            raise self._error(
                f"the gym world reads Box (array) observations; this env's are {space} "
                "(gymnasium.wrappers.FlattenObservation makes them one, then pass the env to pug.gym.env_world)"
            )
        size = int(np.prod(space.shape))
        for _n, attr, k in self.observed:
            if not 0 <= k < size:
                raise self._error(f"^{attr} is (observation {k}), but the observation has {size} elements")
        for _i, attr, k in self.actions:
            if not 0 <= k < self.action_low.size:
                raise self._error(f"^{attr} is (action {k}), but the action has {self.action_low.size} elements")

    def _error(self, message: str) -> PugError:
        return PugError(self.scenario.world_span or self.scenario.span, message)

    # ------------------------------------------------------------ the World interface
    def reseed(self, seed: int | None) -> None:
        """Make the next reset's seed `seed` (then seed + 1, ...), as ^seed does."""
        self.config["seed"] = seed
        self.episode = 0

    def reset(self) -> None:
        seed = self.config.get("seed")
        seed = None if seed is None else int(seed) + self.episode
        self.episode += 1
        options = {
            k.replace("-", "_"): v
            for k, v in self.config.items()
            if k not in ("id", "env", "seed") and not k.startswith("make-")
        }
        obs, _info = self.env.reset(seed=seed, options=options or None)
        self._observe(obs)
        self.commanded: dict[tuple[object, str], float] = {}
        self.rewards: list[float] = []
        self.terminated = self.truncated = False
        self.history: list[dict] = [self.truth()]

    def _observe(self, obs) -> None:
        import numpy as np

        flat = np.asarray(obs, dtype=np.float64).ravel()
        self.entities: list[tuple[str, dict]] = [(etype, dict(attrs)) for etype, attrs in self.rows]
        for n, attr, k in self.observed:
            self.entities[n][1][attr] = float(flat[k])
        self.observation = flat

    def perceive(self) -> Percepts:
        out: Percepts = {}
        for etype, attrs in self.entities:
            out.setdefault(etype, []).append(self._row(attrs))
        return copy.deepcopy(out)

    def act(self, controls: Controls) -> None:
        self.commanded = {}
        for ident, attr, k in self.actions:
            value = float(controls.get((ident, attr), 0.0))
            self.commanded[(ident, attr)] = min(max(value, self.action_low[k]), self.action_high[k])

    def step(self) -> list[WorldEvent]:
        import numpy as np

        action = np.zeros(self.action_low.size, dtype=self.env.action_space.dtype)
        for ident, attr, k in self.actions:
            action[k] = self.commanded.get((ident, attr), 0.0)
        obs, reward, terminated, truncated, _info = self.env.step(action.reshape(self.action_shape))
        self.rewards.append(float(reward))
        self.terminated, self.truncated = bool(terminated), bool(truncated)
        self._observe(obs)
        self.history.append(self.truth())
        return []

    def truth(self) -> dict[object, dict]:
        """What is perceived, by id (the env's hidden state is its own)."""
        return {
            attrs.get("id"): {k: v for k, v in self._row(attrs).items() if k != "id"} for _t, attrs in self.entities
        }

    def _row(self, attrs: dict) -> dict:
        """An entity as perceived: a control attribute holds its last commanded value."""
        ident = attrs.get("id")
        return {k: (self.commanded.get((ident, k), 0.0) if _reference(v) == ACTION else v) for k, v in attrs.items()}

    def out_of_fuel(self) -> bool:
        """The env's episode is over: the world can go on no more."""
        return self.terminated or self.truncated

    @property
    def stop_reason(self) -> str:
        return "the env's episode terminated" if self.terminated else "the env's episode was truncated"


def _reference(value) -> str | None:
    """OBSERVATION or ACTION for a value written (observation K) / (action K)."""
    if isinstance(value, tuple) and len(value) == 2 and value[0] in (OBSERVATION, ACTION):
        if isinstance(value[1], (int, float)) and int(value[1]) == value[1]:
            return value[0]
    return None


WORLD = WorldInfo(
    "gym",
    GymWorld,
    "drives a Gymnasium environment (extra pug[gym]); the scenario's entities map it",
)
