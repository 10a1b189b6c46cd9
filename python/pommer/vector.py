"""``VecEnv``: many games for training, stepped in Rust worker threads with the GIL
released. Learning seats take their actions from one int array per step; the other seats
are engine agents that act inside Rust. Each step writes into numpy arrays the env owns
(allocated once, overwritten by the next step: copy what you keep):

- ``features``      float32 (num_envs, learners, row_len): each learner's row
  (``docs/model.md``); a game that ended is reset at once, so its rows are the new
  game's, and ``final_features`` holds the rows of the step that ended it;
- ``rewards``       float32 (num_envs, learners): the game's reward (+1/-1, paid when
  the game ends) or, with ``reward="shaped"``, the paper's Eq. 1 (the trainer's tracking
  module: per-step exploration, power-up and wood terms, kill and end terms at the end);
- ``terminations``  bool: the game ended by deaths; ``truncations``: by the step limit
  (a tie, still paid its reward);
- ``active``        bool: the learner is alive in ``features``' rows, so its next action
  is played (a dead learner's rows run on until its game ends, when it is paid its final
  reward: add it to the learner's last live step, as the trainer credits it);
- ``result``        uint8 (num_envs,): the ended game's ``Result`` from the first
  learner's side (0 win, 1 loss, 2 tie), 3 where no game ended;
- ``messages``      uint8 (num_envs, learners, 2): in radio games, the words each learner
  heard in ``features``' rows (its teammate's last two; 0, 0 for silence).

In the radio game (``mode="radio"``) a learner's action may carry two words: ``step``
takes ``(num_envs, learners, 3)`` arrays of ``[action, word, word]`` (words 0..=7), and
``(num_envs, learners)`` of action ids is silence. Its rows default to the
``egocentric_memory_message`` layout, which ends with the teammate's words; engine agents
that talk (``talker``) send theirs too.
"""

import numpy as np

from . import _engine, constants, spaces

#: Bounds of every feature value (offsets are signed; docs/model.md): the Box that the
#: Gymnasium and PettingZoo envs declare for feature rows.
FEATURE_LOW, FEATURE_HIGH = -1.0, 1.0

#: Short names of the game modes and the env id each plays.
MODES = {
    "team": "PommeTeamCompetition-v0",
    "ffa": "PommeFFACompetition-v0",
    "1v1": "OneVsOne-v0",
    "radio": "PommeRadioCompetition-v2",
}


def is_radio(env_id):
    """Whether the game of ``env_id`` has a radio (actions carry words)."""
    return _engine.Game(env_id).game_type == constants.GameType.TeamRadio.value


def default_features(env_id):
    """The feature layout rows of ``env_id`` default to: ``egocentric_memory_message``
    (which ends with the teammate's words) in radio games, else ``egocentric``."""
    return "egocentric_memory_message" if is_radio(env_id) else "egocentric"


def seats_of(env_id, learners, opponents, teammate):
    """One entry per seat: None for a learner, an agent spec for the others.
    ``opponents`` is one spec for every enemy seat, or a list of one per enemy seat in
    seat order; ``teammate`` is the spec of a learner's teammate that does not learn."""
    game = _engine.Game(env_id)
    n = game.num_agents
    team = constants.GameType(game.game_type) in (constants.GameType.Team,
                                                  constants.GameType.TeamRadio)
    if learners is None:
        learners = [0, 2] if team and teammate is None else [0]
    learners = [int(s) for s in learners]
    for s in learners:
        if not 0 <= s < n:
            raise ValueError(f"learners: seat {s} is not a seat of {env_id} (0..{n - 1})")
    friends = {s for s in range(n) if team and any((s - l) % 2 == 0 for l in learners)}
    enemies = [s for s in range(n) if s not in learners and s not in friends]
    if isinstance(opponents, str):
        opponents = [opponents] * len(enemies)
    opponents = list(opponents)
    if len(opponents) != len(enemies):
        raise ValueError(f"opponents: {len(opponents)} given for {len(enemies)} enemy seats")
    seats = [None] * n
    for s, spec in zip(enemies, opponents):
        seats[s] = spec
    for s in friends:
        if s not in learners:
            if teammate is None:
                raise ValueError(f"seat {s} is a learner's teammate: name its agent with teammate=")
            seats[s] = teammate
    return seats


class VecEnv:
    """``num_envs`` games of ``mode`` (``team``, ``ffa``, ``1v1``, ``radio`` or an env
    id); ``features=None`` is the mode's default layout (``default_features``)."""

    def __init__(self, num_envs, mode="team", opponents="smart_simple",
                 features=None, seed=0, learners=None, teammate=None,
                 reward="env", threads=None):
        env_id = MODES.get(mode, mode)
        self.seats = seats_of(env_id, learners, opponents, teammate)
        if features is None:
            features = default_features(env_id)
        self._env = _engine.VecEnv(num_envs, env_id, self.seats, features, seed,
                                   reward, threads)
        self.env_id = env_id
        self.num_envs = num_envs
        self.learners = self._env.learners
        self.row_len = self._env.row_len
        self.observation_shape = (self.row_len,)
        self.num_actions = _engine.NUM_ACTIONS
        self.features = features
        self.game_type = constants.GameType(_engine.Game(env_id).game_type)
        #: Whether actions carry words (the radio game).
        self.radio = self.game_type is constants.GameType.TeamRadio
        #: One learner's action space: ``Discrete(6)``, or in the radio game the
        #: reference's ``Tuple(Discrete(6), Discrete(8), Discrete(8))``.
        self.action_space = spaces.action_space(self.game_type)

    def reset(self, seed=None):
        """Starts every game anew; the features array."""
        return self._env.reset(seed)

    def step(self, actions):
        """Plays ``actions`` (ints, shape (num_envs, learners); in the radio game also
        (num_envs, learners, 3), each ``[action, word, word]``); returns
        ``(features, rewards, terminations, truncations)``. With one learner, (num_envs,)
        (and (num_envs, 3) in the radio game) will do."""
        a = np.asarray(actions)
        if a.dtype != np.int64 and a.dtype != np.int32:
            a = a.astype(np.int64)
        if len(self.learners) == 1:
            if a.ndim == 1:
                a = a.reshape(-1, 1)
            elif self.radio and a.ndim == 2 and a.shape[1] == 3:
                a = a.reshape(-1, 1, 3)
        return self._env.step(np.ascontiguousarray(a))

    def observation(self, game, seat):
        """The reference's observation dict of ``seat`` in game ``game`` now (any seat's:
        what a hosted teammate sees, its ``message`` included), for inspection."""
        return self._env.observation(game, seat)

    @property
    def final_features(self):
        return self._env.final_features

    @property
    def active(self):
        return self._env.active

    @property
    def result(self):
        return self._env.result

    @property
    def messages(self):
        return self._env.messages

    @property
    def threads(self):
        return self._env.threads
