//! (to be written) Matches: seats, the step loop with deadlines, results.

use crate::config::ServerConfig;

/// The matches of one server.
pub struct Arena {}

impl Arena {
    /// An arena with the limits of `config`.
    pub fn new(_config: &ServerConfig) -> Arena {
        Arena {}
    }
}
