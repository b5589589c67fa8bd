"""Gymnasium both ways (extra pug[gym]): every bundled scenario as a gymnasium.Env that
passes check_env, and pug as the agent in a Gymnasium env (Pendulum-v1) through the
`gym` world, mapped in .pug."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import pug  # noqa: E402
import pug.gym  # noqa: E402

SCENARIOS = sorted(pug.bundled("scenarios").glob("*.pug"))
HERE = Path(__file__).resolve().parent


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_bundled_scenario_passes_check_env(path):
    env = pug.gym.ScenarioEnv(path)
    with warnings.catch_warnings():
        # what check_env only advises: Box bounds of +-inf and actions not in [-1, 1]
        warnings.filterwarnings("ignore", message=".*(infinity|normalized space).*")
        check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (len(env.observation_names),)
    assert env.action_space.shape == (len(env.action_names),)


def test_a_family_draws_a_new_start_each_episode():
    env = pug.gym.ScenarioEnv(pug.bundled("scenarios/families/approach.pug"))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(infinity|normalized space).*")
        check_env(env, skip_render_check=True)
    names = env.observation_names
    distance = names.index("O1.distance")
    starts = [env.reset(seed=s)[0][distance] for s in (1, 2, 1)]
    assert starts[0] == starts[2] != starts[1]  # the instance is a function of the seed
    assert all(1.0 <= d <= 8.0 for d in starts)  # the family's :draw
    with pytest.raises(pug.PugError, match="observations would change size"):
        pug.gym.ScenarioEnv(pug.bundled("scenarios/families/obstacles.pug"))  # a :repeat


def test_gymnasium_make_builds_one():
    env = gymnasium.make(pug.gym.ENV_ID, path="cart")
    obs, _ = env.reset(seed=0)
    assert env.unwrapped.observation_names[: len(obs)] == ["C1.position", "C1.battery", "C1.force", "M1.position"]
    assert env.step(np.array([1.0], dtype=np.float32))[0][0] == pytest.approx(1.1)  # pushed 0.1 forward


def test_the_action_box_is_the_declared_controls_and_their_max():
    env = pug.gym.ScenarioEnv("approach")  # a bundled scenario by name
    assert env.action_names == ["R1.move-rate", "R1.turn-rate"]
    assert list(env.action_space.high) == pytest.approx([0.1, 5.0])  # kb/rover.pug
    assert list(env.action_space.low) == pytest.approx([-0.1, -5.0])
    obs, info = env.reset(seed=0)
    names = dict(zip(env.observation_names, obs, strict=True))
    assert names["O1.distance"] == pytest.approx(3.0) and names["O1.angle"] == pytest.approx(0.0)
    assert info["goals"] == {"(robot-at ^id (R1 O1))": pytest.approx(0.755)}


def cart_policy(obs, names):
    gap = obs[names.index("M1.position")] - obs[names.index("C1.position")]
    return np.array([np.clip(10.0 * gap, -1.0, 1.0)], dtype=np.float32)


def test_a_policy_reaching_the_goal_terminates_with_the_motive_as_reward():
    env = pug.gym.ScenarioEnv(pug.bundled("scenarios/cart.pug"))
    obs, _ = env.reset(seed=1)
    rewards, terminated, truncated = [], False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(cart_policy(obs, env.observation_names))
        rewards.append(reward)
        # the motive pays 10 x the veracity of (cart-at ^id (C1 M1)) (kb/cart.pug)
        assert reward == pytest.approx(10.0 * info["goals"]["(cart-at ^id (C1 M1))"])
    assert terminated and info["achieved"] and not truncated
    assert rewards[-1] >= 10.0 * 0.99 and rewards[0] < rewards[-1]
    assert info["cycle"] == len(rewards) < 1000


def test_the_cycle_limit_truncates_and_actions_are_clipped():
    env = pug.gym.ScenarioEnv("cart")
    env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        obs, _r, terminated, truncated, _ = env.step(np.array([-5.0], dtype=np.float32))  # clipped to -1
        steps += 1
    assert truncated and not terminated and steps == 1000  # scenarios/cart.pug :max-cycles
    assert obs[env.observation_names.index("C1.force")] == -1.0


def test_episodes_are_deterministic():
    def episode(seed):
        env = pug.gym.ScenarioEnv("avoid-obstacles")
        env.action_space.seed(seed)
        out = [env.reset(seed=seed)[0]]
        for _ in range(50):
            out.append(env.step(env.action_space.sample())[0])
        return np.array(out)

    assert np.array_equal(episode(3), episode(3))
    assert not np.array_equal(episode(3), episode(4))


# ------------------------------------------------------------ pug as the agent


def angle(obs_or_entity):
    return math.atan2(obs_or_entity["sin"], obs_or_entity["cos"])


def test_pug_holds_pendulum_upright_in_the_first_episode():
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"), pug.bundled("kb/pendulum-skills.pug"))
    agent = pug.Agent(kb, learn=False)  # hand-written skills: chains are not learned yet
    first = agent.step()
    assert set(first.controls) == {("P1", "torque")}
    result = agent.run()
    assert result.achieved and result.cycles < 60
    env = agent.world.env.unwrapped  # the Pendulum-v1 the world drove
    theta, speed = env.state
    assert abs(theta) <= 0.2 * 0.01 + 1e-6 and abs(speed) <= 0.01 + 1e-6  # upright at 0.99


@pytest.mark.parametrize("seed", range(5))
def test_from_any_small_angle(seed):
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"), pug.bundled("kb/pendulum-skills.pug"))
    env = gymnasium.make("Pendulum-v1")
    world = pug.gym.env_world(kb, env, seed=100 + seed)  # a different start each time
    agent = pug.Agent(kb, world=world, learn=False)
    assert agent.run().achieved
    first = (world.history[0]["P1"]["cos"], world.history[0]["P1"]["sin"])
    agent.reset()  # a second episode, from the next seed's start
    assert agent.run().achieved and agent.episode == 2
    assert (world.history[0]["P1"]["cos"], world.history[0]["P1"]["sin"]) != first


def test_mapping_mistakes_are_reported_at_the_scenario(tmp_path):
    text = pug.bundled("scenarios/pendulum.pug").read_text(encoding="utf-8")
    include = str(pug.bundled("kb/pendulum.pug"))
    bad = tmp_path / "bad.pug"
    bad.write_text(text.replace('"../kb/pendulum.pug"', f'"{include}"').replace("(observation 2)", "(observation 7)"))
    kb = pug.load(bad)
    with pytest.raises(pug.PugError, match=r"\(observation 7\), but the observation has 3 elements") as err:
        pug.Agent(kb)
    assert err.value.span.file.endswith("bad.pug")
    bad.write_text(text.replace('"../kb/pendulum.pug"', f'"{include}"').replace("Pendulum-v1", "CartPole-v1"))
    with pytest.raises(pug.PugError, match="continuous"):
        pug.Agent(pug.load(bad))


def test_pendulum_is_learned_from_scratch_in_the_first_episode():
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"))  # no skills
    agent = pug.Agent(kb)  # the scenario's seed 0
    result = agent.run()
    assert result.achieved
    source = agent.learned_source()
    assert len(result.learned_skills) == 2 and "^torque +" in source and "^torque -" in source  # both ways
    theta, speed = agent.world.env.unwrapped.state
    assert abs(theta) <= 0.002 + 1e-6 and abs(speed) <= 0.01 + 1e-6


def test_mountain_car_stops_while_coasting():
    """MountainCarContinuous-v0 (tests/gym/mountain-car.pug, its physics in .pug): the
    learned skill pushes toward the flag while that raises at-flag on the next step and
    is not afforded while the car rolls back, so the car coasts; pug's stuck rule (no
    intention for 25 cycles) ends the run there, the car still moving (docs/api.md)."""
    agent = pug.Agent(pug.load(HERE / "gym" / "mountain-car.pug"))
    result = agent.run()
    assert not result.achieved and result.reason == "stuck: no intention runs"
    assert len(result.learned_skills) == 1 and "^force +" in agent.learned_source()  # toward the flag only
    assert abs(agent.world.history[-1]["C1"]["velocity"]) > 1e-3  # it was coasting, not stuck


def test_mountain_car_is_reached_when_coasting_may_last(monkeypatch):
    """Pushing only while it helps, coasting otherwise, pumps the energy the engine
    alone lacks: with the stuck rule relaxed, the flag in the first episode."""
    import pug.stops

    monkeypatch.setattr(pug.stops, "STUCK_CYCLES", 10**6)
    agent = pug.Agent(pug.load(HERE / "gym" / "mountain-car.pug"))
    result = agent.run()
    assert result.achieved and result.cycles < 999
    positions = [h["C1"]["position"] for h in agent.world.history]
    assert min(positions) < -1.0  # it went far up the hill behind first


class Hanging(gymnasium.Wrapper):
    """Pendulum-v1 started hanging down, just off the bottom."""

    def reset(self, **kwargs):
        self.env.reset(**kwargs)
        self.env.unwrapped.state = np.array([math.pi - 0.05, 0.0])
        return self.env.unwrapped._get_obs(), {}


def test_pendulum_is_swung_up_by_the_learned_skills_not_the_hand_written_ones():
    env = Hanging(gymnasium.make("Pendulum-v1", max_episode_steps=400))
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"))
    learned = pug.Agent(kb, world=pug.gym.env_world(kb, env), max_cycles=400).run()
    assert learned.achieved  # pumped up from hanging, then held on top
    kb = pug.load(pug.bundled("scenarios/pendulum.pug"), pug.bundled("kb/pendulum-skills.pug"))
    world = pug.gym.env_world(kb, Hanging(gymnasium.make("Pendulum-v1", max_episode_steps=400)))
    hand = pug.Agent(kb, world=world, learn=False, max_cycles=400).run()
    assert not hand.achieved  # a local controller: it saturates and never lifts it
    assert min(abs(math.atan2(h["P1"]["sin"], h["P1"]["cos"])) for h in world.history) > 2.0


def test_make_arguments_and_reset_options_come_from_the_gym_entity(tmp_path):
    text = pug.bundled("scenarios/pendulum.pug").read_text(encoding="utf-8")
    include = str(pug.bundled("kb/pendulum.pug"))
    path = tmp_path / "moon.pug"
    path.write_text(text.replace('"../kb/pendulum.pug"', f'"{include}"').replace("^seed 0", "^seed 0 ^make-g 1.6"))
    agent = pug.Agent(pug.load(path), learn=False)
    env = agent.world.env.unwrapped
    assert env.g == pytest.approx(1.6)  # ^make-g: gymnasium.make("Pendulum-v1", g=1.6)
    theta, speed = env.state
    assert abs(theta) <= 0.3 and abs(speed) <= 0.3  # ^x-init 0.3 ^y-init 0.3: reset options


@settings(max_examples=25, deadline=None)
@given(actions=st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), min_size=1, max_size=20))
def test_actions_are_clipped_to_the_declared_max(actions):
    env = ENVS.setdefault("approach", pug.gym.ScenarioEnv("approach"))
    env.reset(seed=0)
    names = env.observation_names
    for move, turn in actions:
        obs, *_ = env.step(np.array([move, turn], dtype=np.float32))
        assert env.observation_space.contains(obs)
        assert obs[names.index("R1.move-rate")] == pytest.approx(float(np.clip(np.float32(move), -0.1, 0.1)))
        assert obs[names.index("R1.turn-rate")] == pytest.approx(float(np.clip(np.float32(turn), -5.0, 5.0)))


ENVS: dict = {}  # built once for the property test's examples


class Dot(gymnasium.Env):
    """A user's own env, registered nowhere: a point driven by a 2-D velocity."""

    observation_space = gymnasium.spaces.Box(-10.0, 10.0, (2,), np.float64)
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = self.np_random.uniform(-1.0, 1.0, 2)
        return self.p.copy(), {}

    def step(self, action):
        self.p = self.p + 0.1 * np.clip(action, -1.0, 1.0)
        return self.p.copy(), 0.0, False, False, {}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_any_env_with_a_box_action_space_is_learned_from_scratch(seed):
    kb = pug.load(HERE / "gym" / "dot.pug")
    env = Dot()
    agent = pug.Agent(kb, world=pug.gym.env_world(kb, env, seed=seed))
    result = agent.run()
    assert result.achieved and result.cycles < 200  # from about 4 away at 0.1 a step
    assert np.hypot(*(env.p - [3.0, -2.0])) <= 0.05 + 1e-9  # dot-at at 0.99: within 0.05
    source = agent.learned_source()
    assert "^vx" in source and "^vy" in source  # a skill for each control
