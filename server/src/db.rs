//! (to be written) The SQLite database of matches and replays.

use std::path::Path;

/// The database.
pub struct Db {}

impl Db {
    /// Opens (creating with its schema) the database at `path`.
    pub fn open(_path: &Path) -> anyhow::Result<Db> {
        Ok(Db {})
    }
}
