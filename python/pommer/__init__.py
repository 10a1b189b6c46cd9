"""Pommerman, exactly as the reference (``pommerman`` of MultiAgentLearning/playground)
plays it, on a Rust engine.

- ``pommer.make(env_id, agents)``: the reference's env API (``reset``, ``step``,
  ``act``, ``get_json_info``, ...); agents in ``pommer.agents``.
- ``pommer.pettingzoo.parallel_env(mode=...)``: a PettingZoo ParallelEnv.
- ``pommer.gym.SingleAgentEnv(...)``: a Gymnasium env with one learning seat.
- ``pommer.VecEnv(num_envs, ...)``: many games in Rust threads, numpy in and out.

See docs/python.md.
"""

from . import _engine, agents, characters, constants
from .envs import Pomme
from .vector import VecEnv

#: The reference env ids this package plays.
REGISTRY = list(_engine.env_ids())

__all__ = ["make", "REGISTRY", "Pomme", "VecEnv", "agents", "characters", "constants"]


def make(config_id, agent_list, game_state_file=None, render_mode="human"):
    """An env of ``config_id`` (one of ``REGISTRY``) played by ``agent_list`` (one
    ``pommer.agents.BaseAgent`` per seat), as the reference's ``pommerman.make``."""
    if config_id not in REGISTRY:
        raise ValueError(f"unknown env id {config_id!r}: known are {', '.join(REGISTRY)}")
    env = Pomme(config_id)
    seats = env._game.num_agents
    if len(agent_list) != seats:
        raise ValueError(f"{config_id} has {seats} agents, {len(agent_list)} given")
    for id_, agent in enumerate(agent_list):
        if not isinstance(agent, agents.BaseAgent):
            raise TypeError(f"agent {id_} ({agent!r}) is not a pommer.agents.BaseAgent")
        agent.init_agent(id_, env._game_type)
    env.set_agents(agent_list)
    env.set_init_game_state(game_state_file)
    env.set_render_mode(render_mode)
    return env
