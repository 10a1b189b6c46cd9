//! Python-compatible `random` (MT19937), for reproducing recorded reference decisions.
