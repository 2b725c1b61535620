"""Registers ``biobot_cosim/Navigate-v0`` with Gymnasium (``pip install biobot-cosim[gym]``)::

    import gymnasium as gym
    import biobot_cosim.gym  # noqa: F401 - registers the environment

    env = gym.make("biobot_cosim/Navigate-v0")
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step([1.0, 0.3])

The environment is ``biobot_cosim.api.navigate_env.NavigateEnv``; ``import biobot_cosim`` does not import
Gymnasium (this module does).
"""

from __future__ import annotations

ENV_ID = "biobot_cosim/Navigate-v0"


def register_envs() -> None:
    """Register the environments (idempotent)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        # without gymnasium's passive checker: the environment passes its full check_env (tests/test_gym.py),
        # and the passive checker of gymnasium 1.x marks its first reset checked before running it, so that a
        # first reset the environment refuses (a bad option) breaks the next two steps with a TypeError of
        # its own (gym.make(..., disable_env_checker=False) puts it back, with that flaw)
        register(id=ENV_ID, entry_point="biobot_cosim.api.navigate_env:NavigateEnv", disable_env_checker=True)


register_envs()
