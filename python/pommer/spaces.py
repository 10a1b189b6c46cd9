"""The action space handed to agents' ``act(obs, action_space)``: Gymnasium's
``Discrete(6)`` where Gymnasium is installed, else a small stand-in with the same
``n``, ``sample()`` and ``contains()``."""

import random

try:
    from gymnasium.spaces import Discrete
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
