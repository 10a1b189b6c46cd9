"""The action space handed to agents' ``act(obs, action_space)``: Gymnasium's
``Discrete(6)`` — in radio games ``Tuple((Discrete(6), Discrete(8), Discrete(8)))``, the
action and two words, as the reference's v2 env — where Gymnasium is installed, else
small stand-ins with the same ``n``/``spaces``, ``sample()`` and ``contains()``."""

import operator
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


def radio_action(action, name="action"):
    """A radio game's action as ``[action, word, word]`` of ints, checked: an action id
    alone (silence, as the reference takes it) or an ``(action, word, word)`` tuple, list
    or array (a sample of the radio ``Tuple`` space), with an action id 0..=5 and words
    0..=7. A bad one raises ``ValueError`` naming ``name`` and what is wrong."""
    from .constants import RADIO_NUM_WORDS, RADIO_VOCAB_SIZE

    def whole(value, where):
        try:
            return operator.index(value)
        except TypeError:
            raise ValueError(f"{where}: {value!r} is not an integer") from None

    try:
        parts = list(action)
    except TypeError:
        parts = [whole(action, name)] + [0] * RADIO_NUM_WORDS
    if len(parts) != 1 + RADIO_NUM_WORDS:
        raise ValueError(f"{name}: a radio action is (action, word, word), "
                         f"{len(parts)} values given")
    parts = [whole(v, f"{name}[{i}]") for i, v in enumerate(parts)]
    if not 0 <= parts[0] < 6:
        raise ValueError(f"{name}[0]: {parts[0]} is not an action id "
                         "(0 Stop, 1 Up, 2 Down, 3 Left, 4 Right, 5 Bomb)")
    for i, w in enumerate(parts[1:], 1):
        if not 0 <= w < RADIO_VOCAB_SIZE:
            raise ValueError(f"{name}[{i}]: word {w} is outside 0..={RADIO_VOCAB_SIZE - 1}")
    return parts
