//! The reference SimpleAgent, decision for decision.
