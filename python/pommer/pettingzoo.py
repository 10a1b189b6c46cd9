"""``parallel_env``: Pommerman as a PettingZoo ``ParallelEnv``, every seat an agent of
the caller (``agent_0`` ... ``agent_3``) but those ``hosted`` by engine agents, which
play inside the env. An agent that dies is terminated at that step and leaves
``agents``; when the game ends the others are terminated (by deaths) or truncated (at
the step limit). Rewards are the reference's for each step. When every agent of the
caller is dead before the game ends, the hosted seats play it out within that step, so
that its last rewards and result come with it.

Observations are the reference's dicts (``features=None``; their space,
``ReferenceObservation``, checks exactly those keys, dtypes and shapes), or a feature row
of a layout of docs/model.md (``features="egocentric" | "egocentric_memory" |
"egocentric_memory_message" | "board"``), one float32 Box.

In the radio game (``mode="radio"``) each agent's action space is the reference's
``Tuple(Discrete(6), Discrete(8), Discrete(8))``: an action is ``(action, word, word)``
(an action id alone is silence), and the teammate sees the words in its next
observation, as the dict's ``message`` and at the end of an
``egocentric_memory_message`` row. Hosted agents that talk (``talker``) send theirs."""


import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from . import _engine, constants
from .spaces import action_space as action_space_of
from .spaces import radio_action
from .vector import FEATURE_HIGH, FEATURE_LOW, MODES


class ReferenceObservation(spaces.Space):
    """The reference's observation dict of one seat on a ``size``-cell board; with
    ``radio``, the radio game's, which ends with ``message`` (the teammate's two words)."""

    GRIDS = {"board": np.uint8, "bomb_blast_strength": np.float64, "bomb_life": np.float64,
             "bomb_moving_direction": np.float64, "flame_life": np.float64}
    SCALARS = ("game_type", "blast_strength", "ammo", "step_count")

    def __init__(self, size, num_agents, seed=None, radio=False):
        super().__init__(shape=None, dtype=None, seed=seed)
        self.size, self.num_agents, self.radio = size, num_agents, radio

    def contains(self, x):
        if not isinstance(x, dict):
            return False
        for key, dtype in self.GRIDS.items():
            a = x.get(key)
            if not isinstance(a, np.ndarray) or a.dtype != dtype or a.shape != (self.size,) * 2:
                return False
        position = x.get("position")
        items = [x.get("teammate")] + list(x.get("enemies", []))
        if self.radio:
            message = x.get("message")
            if not (isinstance(message, tuple) and len(message) == constants.RADIO_NUM_WORDS
                    and all(isinstance(w, int) and 0 <= w < constants.RADIO_VOCAB_SIZE
                            for w in message)):
                return False
        elif "message" in x:
            return False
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
        obs = {"alive": [10 + i for i in range(self.num_agents)], "board": board, **zeros,
               "game_type": 1, "game_env": "pommerman.envs.v0:Pomme",
               "position": tuple(int(v) for v in rng.integers(0, self.size, 2)),
               "blast_strength": 2, "can_kick": False, "teammate": constants.Item.AgentDummy,
               "ammo": 1, "enemies": [], "step_count": 0}
        if self.radio:
            obs.update(game_type=constants.GameType.TeamRadio.value,
                       game_env="pommerman.envs.v2:Pomme",
                       message=tuple(int(w) for w in rng.integers(
                           0, constants.RADIO_VOCAB_SIZE, constants.RADIO_NUM_WORDS)))
        return obs

    @property
    def is_np_flattenable(self):
        return False


def parallel_env(mode="team", features=None, render_mode=None, hosted=None):
    """A ParallelEnv of ``mode`` (``team``, ``ffa``, ``1v1``, ``radio`` or an env id).
    ``hosted`` maps seats to the engine agents that play them inside the env (an agent
    name, ``simple``, ``talker``, ..., or an ONNX path); the other seats are the
    caller's agents."""
    return PommermanParallelEnv(mode, features, render_mode, hosted)


class PommermanParallelEnv(ParallelEnv):
    """The ParallelEnv ``parallel_env`` makes: the caller's agents ``agent_<seat>``."""

    metadata = {"name": "pommerman_v0", "render_modes": ["rgb_array"],
                "is_parallelizable": True}

    def __init__(self, mode="team", features=None, render_mode=None, hosted=None):
        self.env_id = MODES.get(mode, mode)
        self._game = _engine.Game(self.env_id)
        n = self._game.num_agents
        game_type = constants.GameType(self._game.game_type)
        self._radio = game_type is constants.GameType.TeamRadio
        self._hosted = {}
        for seat, spec in (hosted or {}).items():
            if not (isinstance(seat, int) and 0 <= seat < n):
                raise ValueError(f"hosted: {seat!r} is not a seat of {self.env_id} (0..{n - 1})")
            self._hosted[seat] = str(spec)
        if len(self._hosted) == n:
            raise ValueError("hosted: every seat is hosted, none is left to the caller")
        # Made now so that a bad spec is refused here; reset(seed) makes them anew.
        self._natives = self._make_natives(0)
        self._seats = {f"agent_{i}": i for i in range(n) if i not in self._hosted}
        self.possible_agents = list(self._seats)
        self.agents = []
        self.render_mode = render_mode
        self._features = features
        self._featurizers = ({a: _engine.Featurizer(features) for a in self.possible_agents}
                             if features else None)
        if features:
            shape = (_engine.Featurizer(features).row_len,)
            make = lambda: spaces.Box(FEATURE_LOW, FEATURE_HIGH, shape, np.float32)  # noqa: E731
        else:
            make = lambda: ReferenceObservation(self._game.board_size, n,  # noqa: E731
                                                radio=self._radio)
        self._observation_spaces = {a: make() for a in self.possible_agents}
        self._action_spaces = {a: action_space_of(game_type) for a in self.possible_agents}

    def _make_natives(self, seed):
        """The hosted seats' engine agents, their randomness drawn from ``seed``."""
        return {seat: _engine.NativeAgent(spec, (seed * 8 + seat) % 2**64)
                for seat, spec in self._hosted.items()}

    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    def _observe(self, agents):
        if self._featurizers is None:
            dicts = self._game.observations()
            return {a: dicts[self._seats[a]] for a in agents}
        # Every agent's memory sees every step, alive or not, so it is one row a step.
        rows = {a: f.featurize(self._game, self._seats[a]) for a, f in self._featurizers.items()}
        return {a: rows[a] for a in agents}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._game.seed(seed)
            self._natives = self._make_natives(seed)
        else:
            for native in self._natives.values():
                native.reset()
        self._game.reset()
        for f in (self._featurizers or {}).values():
            f.reset()
        self.agents = list(self.possible_agents)
        return self._observe(self.agents), {a: {} for a in self.agents}

    def _joint(self, actions):
        """One action per seat for ``Game.step``: the caller's ``actions`` (checked, with
        their words in the radio game; a missing one is Stop) and the hosted agents'."""
        joint = []
        for seat in range(self._game.num_agents):
            native = self._natives.get(seat)
            if native is None:
                agent = f"agent_{seat}"
                given = actions.get(agent, 0)
                joint.append(radio_action(given, f"actions[{agent!r}]") if self._radio
                             else int(given))
            elif self._game.alive(seat):
                joint.append(self._game.act(seat, native))
            else:
                joint.append(0)
        return joint

    def step(self, actions):
        rewards, done = self._game.step(self._joint(actions))
        while not done and not any(self._game.alive(s) for s in self._seats.values()):
            # Only hosted seats are left: they play the game out.
            rewards, done = self._game.step(self._joint({}))
        before = self.agents
        obs = self._observe(before)
        timed_out = done and self._game.step_count >= self._game.max_steps
        info = self._game.info()
        terminations, truncations = {}, {}
        for a in before:
            alive = self._game.alive(self._seats[a])
            truncations[a] = timed_out and alive
            terminations[a] = (done or not alive) and not truncations[a]
        self.agents = [a for a in before if not (terminations[a] or truncations[a])]
        rewards = {a: float(rewards[self._seats[a]]) for a in before}
        infos = {a: ({"result": info["result"].value} if done else {}) for a in before}
        return obs, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return self._game.rgb()
        return None

    def close(self):
        pass
