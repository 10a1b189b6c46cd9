"""Agents: the reference's ``BaseAgent`` (subclass it as for the reference: ``act(obs,
action_space)``, ``init_agent``, ``episode_end``, ``shutdown``) and the engine's own
agents, which play inside Rust when their env runs them and from an observation dict
when called on their own.

``SimpleAgent`` is the reference's SimpleAgent decision for decision; its randomness is a
stream compatible with Python's ``random`` that ``agent.seed(s)`` seeds as
``random.seed(s)`` would (the reference's SimpleAgent draws from the global ``random``).
As in the reference, an agent's memory of the game (SimpleAgent's recently visited cells)
is not cleared by ``env.reset()``: make new agents for a new game to start afresh.
"""

import json

import numpy as np

from . import _engine, characters


class BaseAgent:
    """The parent of every agent, with the reference's methods."""

    def __init__(self, character=characters.Bomber):
        self._character = character

    def __getattr__(self, attr):
        # The character's state (agent_id, is_alive, position, ...) reads through, as
        # in the reference. Guard against recursion before __init__ has run.
        if attr == "_character":
            raise AttributeError(attr)
        return getattr(self._character, attr)

    def act(self, obs, action_space):
        raise NotImplementedError()

    def episode_end(self, reward):
        """Called when a game ends, with this agent's reward."""

    def init_agent(self, id_, game_type):
        """Makes the agent's character for seat ``id_`` of a game of ``game_type``."""
        if isinstance(self._character, type):
            self._character = self._character(id_, game_type)
        else:
            self._character._game_type = game_type
            self._character.set_agent_id(id_)

    @staticmethod
    def has_user_input():
        return False

    def shutdown(self):
        """Called when the env closes."""


def _plain(value):
    """``json.dumps``'s fallback for an observation's numpy and enum values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if hasattr(value, "value"):
        return value.value
    raise TypeError(f"observation value {value!r} is not JSON")


def observation_json(obs):
    """An observation dict as the reference's JSON of it (what its HttpAgent sends)."""
    return json.dumps(obs, default=_plain)


class EngineAgent(BaseAgent):
    """An agent of the engine, made from its spec (an agent name or an ONNX path)."""

    def __init__(self, spec, seed=0, character=characters.Bomber):
        super().__init__(character)
        self._native = _engine.NativeAgent(spec, seed)

    def act(self, obs, action_space=None):
        return self._native.act_json(observation_json(obs))

    def seed(self, seed):
        """Seeds the agent's random stream as ``random.seed(seed)`` would."""
        self._native.seed(seed)

    def reset_memory(self):
        """Forgets the game played so far."""
        self._native.reset()


class SimpleAgent(EngineAgent):
    """The reference's SimpleAgent, exactly."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("simple", seed, character)


class SmartSimpleAgent(EngineAgent):
    """SimpleAgent that never takes a definitely suicidal action (the paper's SS)."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("smart_simple", seed, character)


class SmartSimpleNoBombAgent(EngineAgent):
    """SmartSimple that never lays bombs (the paper's SS-NB)."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("smart_simple_nobomb", seed, character)


class StaticAgent(EngineAgent):
    """Always Stop."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("static", seed, character)


class RandomAgent(EngineAgent):
    """Uniform over the six actions."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("random", seed, character)


class TalkerAgent(EngineAgent):
    """Uniform over the six actions; in radio games it sends two uniform random words with
    each, so ``act`` answers ``[action, word, word]`` there (a partner that talks)."""

    def __init__(self, seed=0, character=characters.Bomber):
        super().__init__("talker", seed, character)


class PolicyAgent(EngineAgent):
    """An ONNX policy file (``policies/agent0.onnx``, or one the trainer wrote), played
    greedily, or sampled from its softmax with ``sample=True``."""

    def __init__(self, path, sample=False, seed=0, character=characters.Bomber):
        spec = f"{path}+sample" if sample else str(path)
        super().__init__(spec, seed, character)
