"""``SingleAgentEnv``: a Gymnasium env with one learning seat; the other seats are engine
agents playing inside Rust. It is a one-game ``pommer.VecEnv``, so rewards and features
are the vectorised env's. Once the learner is dead, the rest of its game plays out inside
that ``step`` (its actions would not be played), so an episode ends with the game and
its last reward is the game's outcome."""

import gymnasium
import numpy as np
from gymnasium import spaces

from .vector import FEATURE_HIGH, FEATURE_LOW, VecEnv


class SingleAgentEnv(gymnasium.Env):
    """One learner (seat ``seat``) against ``opponents`` (with ``teammate`` in Team)."""

    metadata = {"render_modes": []}

    def __init__(self, mode="team", opponents="smart_simple", teammate="smart_simple",
                 features="egocentric", reward="env", seat=0, seed=0):
        self._vec = VecEnv(1, mode, opponents=opponents, features=features, seed=seed,
                           learners=[seat], teammate=teammate, reward=reward, threads=1)
        self.observation_space = spaces.Box(FEATURE_LOW, FEATURE_HIGH,
                                            shape=self._vec.observation_shape,
                                            dtype=np.float32)
        self.action_space = spaces.Discrete(self._vec.num_actions)
        self._actions = np.zeros((1, 1), dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._vec.reset(seed).reshape(-1).copy(), {}

    def step(self, action):
        self._actions[0, 0] = int(action)
        total = 0.0
        while True:
            feats, rewards, terms, truncs = self._vec.step(self._actions)
            total += float(rewards[0, 0])
            if terms[0, 0] or truncs[0, 0]:
                obs = self._vec.final_features.reshape(-1).copy()
                info = {"result": int(self._vec.result[0])}
                return obs, total, bool(terms[0, 0]), bool(truncs[0, 0]), info
            if self._vec.active[0, 0]:
                return feats.reshape(-1).copy(), total, False, False, {}
