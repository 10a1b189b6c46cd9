"""``SingleAgentEnv``: a Gymnasium env with one learning seat; the other seats are engine
agents playing inside Rust. It is a one-game ``pommer.VecEnv``, so rewards and features
are the vectorised env's. Once the learner is dead, the rest of its game plays out inside
that ``step`` (its actions would not be played), so an episode ends with the game and
its last reward is the game's outcome.

In the radio game (``mode="radio"``) the action space is the reference's
``Tuple(Discrete(6), Discrete(8), Discrete(8))``: an action is ``(action, word, word)``
(an action id alone is silence), the words go to the learner's teammate, and the rows
(``egocentric_memory_message`` by default) end with the words the teammate sent."""

import gymnasium
import numpy as np
from gymnasium import spaces

from .spaces import radio_action
from .vector import FEATURE_HIGH, FEATURE_LOW, VecEnv


class SingleAgentEnv(gymnasium.Env):
    """One learner (seat ``seat``) against ``opponents`` (with ``teammate`` in Team and
    radio games); ``features=None`` is the mode's default layout."""

    metadata = {"render_modes": []}

    def __init__(self, mode="team", opponents="smart_simple", teammate="smart_simple",
                 features=None, reward="env", seat=0, seed=0):
        self._vec = VecEnv(1, mode, opponents=opponents, features=features, seed=seed,
                           learners=[seat], teammate=teammate, reward=reward, threads=1)
        self.observation_space = spaces.Box(FEATURE_LOW, FEATURE_HIGH,
                                            shape=self._vec.observation_shape,
                                            dtype=np.float32)
        self.action_space = self._vec.action_space
        self._radio = self._vec.radio
        self._actions = np.zeros((1, 1, 3) if self._radio else (1, 1), dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._vec.reset(seed).reshape(-1).copy(), {}

    def step(self, action):
        if self._radio:
            # Checked here, so that the error names the action rather than the VecEnv's array.
            self._actions[0, 0] = radio_action(action)
        else:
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
