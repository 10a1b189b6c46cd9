"""``Pomme``: the reference's env class (``pommerman.envs.v0.Pomme``) on the engine. Its
methods and their results are the reference's — ``reset``, ``step``, ``act``,
``get_observations``, ``get_json_info``, ``set_json_info``, ``render``, ``seed`` — and
agents written for the reference run in it unchanged. Engine agents in it act inside
Rust, on the same observations."""

import json
import os
import random

import numpy as np

from . import _engine, constants, spaces
from .agents import EngineAgent


class Pomme:
    """A game of env id ``env_id`` (see ``pommer.REGISTRY``)."""

    metadata = {"render.modes": ["human", "rgb_array"]}

    def __init__(self, env_id, seed=0):
        self._game = _engine.Game(env_id, seed)
        self.spec_id = env_id
        self._game_type = constants.GameType(self._game.game_type)
        self._board_size = self._game.board_size
        self._max_steps = self._game.max_steps
        self._is_partially_observable = self._game.partially_observable
        self._agent_view_size = self._game.view_size or None
        self._agents = None
        self._init_game_state = None
        self._mode = "human"
        self.training_agent = None
        self.action_space = spaces.action_space(self._game_type)

    # -- setting up, as the reference ----------------------------------------------------

    def set_agents(self, agents):
        self._agents = agents
        for agent in agents:
            character = agent.__dict__.get("_character")
            if hasattr(character, "_bind"):
                character._bind(self._game)
        # Engine agents whose `act` no subclass replaced play inside Rust.
        self._natives = [agent._native if isinstance(agent, EngineAgent)
                         and type(agent).act is EngineAgent.act else None
                         for agent in agents]

    def set_training_agent(self, agent_id):
        """The seat whose action the caller gives: ``act`` leaves it out."""
        self.training_agent = agent_id

    def set_init_game_state(self, game_state_file):
        """Starts every ``reset()`` from the state in ``game_state_file`` (a JSON file of
        ``get_json_info()``'s form), or from new boards when it is None."""
        self._init_game_state = None
        if game_state_file:
            with open(game_state_file, "r") as f:
                self._init_game_state = json.loads(f.read())

    def set_render_mode(self, mode):
        self._mode = mode

    # -- playing ---------------------------------------------------------------------------

    def act(self, obs):
        """The actions of every agent but the training agent: an engine agent acts in
        Rust; any other agent's ``act(obs[id], action_space)`` is called. Dead agents
        send Stop."""
        if self.training_agent is None and None not in self._natives:
            return self._game.act_all(self._natives)
        actions = []
        for agent, native in zip(self._agents, self._natives):
            seat = agent.agent_id
            if seat == self.training_agent:
                continue
            if not self._game.alive(seat):
                actions.append(constants.Action.Stop.value)
            elif native is not None:
                actions.append(self._game.act(seat, native))
            else:
                actions.append(agent.act(obs[seat], self.action_space))
        return actions

    def get_observations(self):
        """One observation dict per agent."""
        return self._game.observations()

    def reset(self):
        """A new game (or the initial state set with ``set_init_game_state``); its
        observations."""
        if self._init_game_state is not None:
            self.set_json_info()
        else:
            self._game.reset()
        return self.get_observations()

    def reset_reference(self, seed):
        """A new game that is the reference's own for ``seed``: what ``random.seed(seed)``
        followed by ``env.reset()`` gives in the reference (CPython 3.8 to 3.10), board,
        items and agents; its observations. (``reset`` draws from our fast generator.)
        Python seeds an int by its absolute value; up to 2**64 - 1 here."""
        self._game.reset_reference(abs(int(seed)))
        return self.get_observations()

    def step(self, actions):
        """One step: ``(observations, rewards, done, info)``, as the reference."""
        obs, rewards, done, info = self._game.step_observe(actions)
        if done and self._agents is not None:
            for agent in self._agents:
                agent.episode_end(rewards[agent.agent_id])
        return obs, rewards, done, info

    def seed(self, seed=None):
        """Seeds the boards of the next games; returns ``[seed]``."""
        if seed is None:
            seed = random.SystemRandom().randrange(2**63)
        self._game.seed(seed)
        return [seed]

    def render(self, mode=None, close=False, record_pngs_dir=None,
               record_json_dir=None, do_sleep=True):
        """``rgb_array``: the board as an image array (H, W, 3) of uint8; ``human``: a
        text picture printed (no window). ``record_json_dir`` saves the state as JSON."""
        if record_json_dir:
            self.save_json(record_json_dir)
        mode = mode or self._mode
        if mode in ("rgb_array", "rgb_pixel"):
            return self._game.rgb()
        if mode == "human":
            print(self._game.text())
            return None
        raise ValueError(f"render mode {mode!r}: known are 'human' and 'rgb_array'")

    def close(self):
        for agent in self._agents or []:
            agent.shutdown()

    # -- state JSON, as the reference --------------------------------------------------------

    def get_json_info(self):
        """The state: each key's value a JSON string."""
        return self._game.get_json_info()

    def set_json_info(self):
        """Sets the state to ``self._init_game_state``."""
        self._game.set_json(json.dumps(self._init_game_state))

    def save_json(self, record_json_dir):
        info = self.get_json_info()
        path = os.path.join(record_json_dir, "{0:0=3d}.json".format(self._game.step_count))
        with open(path, "w") as f:
            f.write(json.dumps(info, sort_keys=True, indent=4))

    @property
    def _step_count(self):
        return self._game.step_count

    @staticmethod
    def featurize(obs):
        """The reference's flat float32 vector of an observation: board, bomb blast
        strengths and lives, position, ammo, blast strength, can_kick, teammate and
        enemies' item values."""
        parts = [
            np.asarray(obs["board"]).reshape(-1),
            np.asarray(obs["bomb_blast_strength"]).reshape(-1),
            np.asarray(obs["bomb_life"]).reshape(-1),
            np.asarray(obs["position"]),
            [obs["ammo"], obs["blast_strength"], obs["can_kick"], obs["teammate"].value],
            [e.value for e in obs["enemies"]],
        ]
        return np.concatenate([np.asarray(p, dtype=np.float32) for p in parts])
