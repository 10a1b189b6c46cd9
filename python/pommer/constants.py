"""The reference's constants and enums, with the same names and values
(``pommerman.constants``), so that agents written for the reference import them
unchanged."""

from enum import Enum

BOARD_SIZE = 11
BOARD_SIZE_ONE_VS_ONE = 8
NUM_RIGID = 36
NUM_WOOD = 36
NUM_ITEMS = 20
NUM_RIGID_ONE_VS_ONE = 16
NUM_WOOD_ONE_VS_ONE = 16
NUM_ITEMS_ONE_VS_ONE = 10
AGENT_VIEW_SIZE = 4
MAX_STEPS = 800
DEFAULT_BLAST_STRENGTH = 2
DEFAULT_BOMB_LIFE = 9
FIRST_COLLAPSE = 500
RENDER_FPS = 15
RADIO_VOCAB_SIZE = 8
RADIO_NUM_WORDS = 2


class Item(Enum):
    """What a board cell holds (the values of an observation's ``board``)."""

    Passage = 0
    Rigid = 1
    Wood = 2
    Bomb = 3
    Flames = 4
    Fog = 5
    ExtraBomb = 6
    IncrRange = 7
    Kick = 8
    AgentDummy = 9
    Agent0 = 10
    Agent1 = 11
    Agent2 = 12
    Agent3 = 13


class GameType(Enum):
    """The kinds of game (an observation's ``game_type`` is its value)."""

    FFA = 1
    Team = 2
    TeamRadio = 3
    OneVsOne = 4


class Action(Enum):
    """An agent's six actions."""

    Stop = 0
    Up = 1
    Down = 2
    Left = 3
    Right = 4
    Bomb = 5


class Result(Enum):
    """How a game stands after a step (``info["result"]``)."""

    Win = 0
    Loss = 1
    Tie = 2
    Incomplete = 3
