"""The Gymnasium and PettingZoo environments: API checks and episodes."""

import numpy as np
import pytest

from conftest import need

gymnasium = need("gymnasium", "gym")
need("pettingzoo", "gym")

import skein  # noqa: E402
import skein.gym as sg  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402


@pytest.mark.parametrize("env_id", ["skein/Hover-v0", "skein/Formation-v0"])
def test_gymnasium_check_env(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)


def test_make_by_module_path_imports_the_module():
    env = gymnasium.make("skein.gym:skein/Hover-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,)


def test_observation_holds_the_neighbours_messages():
    env = sg.FormationEnv(scenario="pair-hover-self", uav=2)
    assert env.observation_space.shape == (12 + 8,)
    obs, _ = env.reset(seed=3)
    assert obs[12 + 7] == 0.0  # nothing received yet
    for _ in range(50):
        obs, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert obs[12 + 7] == 1.0  # UAV 1's messages arrive
    assert 0.0 <= obs[12 + 6] < 1.0  # and are fresh


def test_a_zero_policy_on_the_leader_linked_uav_is_not_the_formation_law():
    # The policy's command replaces the law's: holding still on the ground leaves
    # the formation error large, the law's own flight brings it down.
    env = sg.FormationEnv(scenario="hover-yaw", uav=1, episode_s=5.0)
    env.reset(seed=1)
    for _ in range(250):
        obs, r, term, trunc, info = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
    assert info["formation_error_m"] > 5.0
    law = skein.Simulation(skein.bundled_scenario("hover-yaw"))
    law.run_until(5.0)
    assert law.state()["formation_error_m"][0] < info["formation_error_m"]


def test_a_random_policy_episode_ends_and_is_seeded():
    def episode(seed):
        env = sg.make("skein/Formation-v0", episode_s=10.0)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        total, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            assert np.all(np.isfinite(obs))
            total += r
            steps += 1
            if term or trunc:
                return total, steps, term
    a, b = episode(5), episode(5)
    assert a == b
    total, steps, term = a
    assert steps == 500 or term
    assert total < 0


def test_render_gives_an_rgb_frame():
    env = sg.FormationEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert (frame != 255).any()
    assert sg.FormationEnv().render() is None


def test_pettingzoo_parallel_api():
    parallel_api_test(sg.parallel_env(scenario="pair-hover-self"), num_cycles=300)
    parallel_api_test(sg.parallel_env(scenario="ring5-hover-self"), num_cycles=100)


def test_parallel_env_agents_and_episode():
    env = sg.parallel_env(scenario="ring5-hover-self", episode_s=2.0)
    obs, infos = env.reset(seed=2)
    assert env.agents == ["uav1", "uav2", "uav3", "uav4", "uav5"]
    steps = 0
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
    assert steps == 100


def test_a_bad_action_period_is_refused():
    with pytest.raises(ValueError, match="whole number of plant ticks"):
        sg.FormationEnv(action_period_s=0.0005)
