"""``Bomber``: an agent's character, as the reference's ``characters.Bomber`` shows it
(``agent_id``, ``is_alive``, ``position``, ``ammo``, ``blast_strength``, ``can_kick``,
``teammate``, ``enemies``). Once its env has started a game, the character reads these
from the engine's state, so they are always the game's."""

from . import constants


class Bomber:
    """The character of seat ``agent_id`` in a game of ``game_type``."""

    def __init__(self, agent_id=None, game_type=None):
        self._game_type = game_type
        self._game = None
        self._start = dict(ammo=1, is_alive=True,
                           blast_strength=constants.DEFAULT_BLAST_STRENGTH,
                           can_kick=False, position=None)
        if agent_id is not None:
            self.set_agent_id(agent_id)

    def set_agent_id(self, agent_id):
        """Sets the seat, its teammate and its enemies as the reference does."""
        self.agent_id = agent_id
        item = lambda i: constants.Item(10 + i)  # noqa: E731
        if self._game_type == constants.GameType.FFA:
            self.teammate = constants.Item.AgentDummy
            self.enemies = [item(i) for i in range(4) if i != agent_id]
        elif self._game_type == constants.GameType.OneVsOne:
            self.teammate = constants.Item.AgentDummy
            self.enemies = [item(i) for i in range(2) if i != agent_id]
        else:
            mate = (agent_id + 2) % 4
            self.teammate = item(mate)
            self.enemies = [item(i) for i in range(4) if i not in (agent_id, mate)]
            self.enemies.append(constants.Item.AgentDummy)

    def _bind(self, game):
        """Reads from ``game`` (a ``pommer._engine.Game``) from now on."""
        self._game = game

    def _stat(self, index, key):
        if self._game is None:
            return self._start[key]
        return self._game.agent(self.agent_id)[index]

    @property
    def is_alive(self):
        return self._stat(0, "is_alive")

    @property
    def position(self):
        return self._stat(1, "position")

    @property
    def ammo(self):
        return self._stat(2, "ammo")

    @property
    def blast_strength(self):
        return self._stat(3, "blast_strength")

    @property
    def can_kick(self):
        return self._stat(4, "can_kick")
