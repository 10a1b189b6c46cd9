"""Clients for the Pommerman server: matches over WebSocket, actions over HTTP."""

from .act import ActClient, ActError
from .match import MatchResult, ProtocolError, play

__all__ = ["ActClient", "ActError", "MatchResult", "ProtocolError", "play"]
