"""The action space handed to agents' ``act(obs, action_space)``: Gymnasium's
``Discrete(6)`` — in radio games ``Tuple((Discrete(6), Discrete(8), Discrete(8)))``, the
action and two words, as the reference's v2 env — where Gymnasium is installed, else
small stand-ins with the same ``n``/``spaces``, ``sample()`` and ``contains()``."""

import random

try:
    from gymnasium.spaces import Discrete, Tuple
except ImportError:  # the core package needs only numpy

    class Discrete:
        """``n`` actions, 0 to n - 1."""

        def __init__(self, n, seed=None):
            self.n = n
            self._random = random.Random(seed)

        def sample(self):
            return self._random.randrange(self.n)

        def contains(self, x):
            return isinstance(x, int) and 0 <= x < self.n

        def seed(self, seed=None):
            self._random.seed(seed)
            return [seed]

        def __repr__(self):
            return f"Discrete({self.n})"

    class Tuple:
        """One value from each of ``spaces``."""

        def __init__(self, spaces, seed=None):
            self.spaces = tuple(spaces)
            if seed is not None:
                self.seed(seed)

        def sample(self):
            return tuple(s.sample() for s in self.spaces)

        def contains(self, x):
            return (isinstance(x, (tuple, list)) and len(x) == len(self.spaces)
                    and all(s.contains(v) for s, v in zip(self.spaces, x)))

        def seed(self, seed=None):
            for i, s in enumerate(self.spaces):
                s.seed(None if seed is None else seed + i)
            return [seed]

        def __repr__(self):
            return f"Tuple({', '.join(map(repr, self.spaces))})"


def action_space(game_type):
    """The action space of ``game_type`` (a ``constants.GameType``)."""
    from .constants import GameType, RADIO_NUM_WORDS, RADIO_VOCAB_SIZE

    if game_type is GameType.TeamRadio:
        words = [Discrete(RADIO_VOCAB_SIZE) for _ in range(RADIO_NUM_WORDS)]
        return Tuple([Discrete(6)] + words)
    return Discrete(6)
