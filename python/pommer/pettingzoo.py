"""``parallel_env``: Pommerman as a PettingZoo ``ParallelEnv``, every seat an agent of
the caller (``agent_0`` ... ``agent_3``). An agent that dies is terminated at that step
and leaves ``agents``; when the game ends the others are terminated (by deaths) or
truncated (at the step limit). Rewards are the reference's for each step.

Observations are the reference's dicts (``features=None``; their space,
``ReferenceObservation``, checks exactly those keys, dtypes and shapes), or a feature row
of a layout of docs/model.md (``features="egocentric" | "egocentric_memory" |
"board"``), one float32 Box."""


import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _engine, constants
from .vector import FEATURE_HIGH, FEATURE_LOW, MODES


class ReferenceObservation(spaces.Space):
    """The reference's observation dict of one seat on a ``size``-cell board."""

    GRIDS = {"board": np.uint8, "bomb_blast_strength": np.float64, "bomb_life": np.float64,
             "bomb_moving_direction": np.float64, "flame_life": np.float64}
    SCALARS = ("game_type", "blast_strength", "ammo", "step_count")

    def __init__(self, size, num_agents, seed=None):
        super().__init__(shape=None, dtype=None, seed=seed)
        self.size, self.num_agents = size, num_agents

    def contains(self, x):
        if not isinstance(x, dict):
            return False
        for key, dtype in self.GRIDS.items():
            a = x.get(key)
            if not isinstance(a, np.ndarray) or a.dtype != dtype or a.shape != (self.size,) * 2:
                return False
        position = x.get("position")
        items = [x.get("teammate")] + list(x.get("enemies", []))
        return (all(isinstance(x.get(k), int) for k in self.SCALARS)
                and isinstance(x.get("can_kick"), bool)
                and isinstance(x.get("alive"), list)
                and isinstance(position, tuple) and len(position) == 2
                and all(0 <= p < self.size for p in position)
                and all(isinstance(i, constants.Item) for i in items))

    def sample(self, mask=None):
        """A dict of the right form (not a reachable game position)."""
        rng = self.np_random
        board = rng.integers(0, 14, (self.size, self.size)).astype(np.uint8)
        zeros = {k: np.zeros((self.size, self.size)) for k in list(self.GRIDS)[1:]}
        return {"alive": [10 + i for i in range(self.num_agents)], "board": board, **zeros,
                "game_type": 1, "game_env": "pommerman.envs.v0:Pomme",
                "position": tuple(int(v) for v in rng.integers(0, self.size, 2)),
                "blast_strength": 2, "can_kick": False, "teammate": constants.Item.AgentDummy,
                "ammo": 1, "enemies": [], "step_count": 0}

    @property
    def is_np_flattenable(self):
        return False


def parallel_env(mode="team", features=None, render_mode=None):
    """A ParallelEnv of ``mode`` (``team``, ``ffa``, ``1v1`` or an env id)."""
    return PommermanParallelEnv(mode, features, render_mode)


class PommermanParallelEnv(ParallelEnv):
    metadata = {"name": "pommerman_v0", "render_modes": ["rgb_array"],
                "is_parallelizable": True}

    def __init__(self, mode="team", features=None, render_mode=None):
        self.env_id = MODES.get(mode, mode)
        self._game = _engine.Game(self.env_id)
        n = self._game.num_agents
        self.possible_agents = [f"agent_{i}" for i in range(n)]
        self.agents = []
        self.render_mode = render_mode
        self._features = features
        self._featurizers = ([_engine.Featurizer(features) for _ in range(n)]
                             if features else None)
        if features:
            shape = (self._featurizers[0].row_len,)
            make = lambda: spaces.Box(FEATURE_LOW, FEATURE_HIGH, shape, np.float32)  # noqa: E731
        else:
            make = lambda: ReferenceObservation(self._game.board_size, n)  # noqa: E731
        self._observation_spaces = {a: make() for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(6) for a in self.possible_agents}

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    def _observe(self, agents):
        if self._featurizers is None:
            dicts = self._game.observations()
            return {a: dicts[int(a[6:])] for a in agents}
        # Every seat's memory sees every step, alive or not, so it is one row a step.
        rows = [f.featurize(self._game, s) for s, f in enumerate(self._featurizers)]
        return {a: rows[int(a[6:])] for a in agents}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._game.seed(seed)
        self._game.reset()
        for f in self._featurizers or []:
            f.reset()
        self.agents = list(self.possible_agents)
        return self._observe(self.agents), {a: {} for a in self.agents}

    def step(self, actions):
        joint = [int(actions.get(a, 0)) for a in self.possible_agents]
        rewards, done = self._game.step(joint)
        before = self.agents
        obs = self._observe(before)
        timed_out = done and self._game.step_count >= self._game.max_steps
        info = self._game.info()
        terminations, truncations = {}, {}
        for a in before:
            alive = self._game.alive(int(a[6:]))
            truncations[a] = timed_out and alive
            terminations[a] = (done or not alive) and not truncations[a]
        self.agents = [a for a in before if not (terminations[a] or truncations[a])]
        rewards = {a: float(rewards[int(a[6:])]) for a in before}
        infos = {a: ({"result": info["result"].value} if done else {}) for a in before}
        return obs, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return self._game.rgb()
        return None

    def close(self):
        pass
