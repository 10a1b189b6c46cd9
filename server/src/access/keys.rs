//! API keys: `pmk_` and 64 hex digits of the operating system's randomness, shown once
//! when made and stored only as their SHA-256 (table `api_keys`, made by
//! [`crate::db::MIGRATIONS`] step 3). A key has a name, which is what answers show of its
//! owner. Keys are made by the operator (`POST /admin/keys`, or `server keys create`
//! offline on the database) or by self-registration (`POST /keys`, with
//! `--open-registration`), and revoked by the operator.
//!
//! [`Keys`] answers which key a request's key is from a cache of the table, refreshed
//! from it once an entry is older than [`CACHE_TTL`]: keys made or revoked by another
//! process on the same database (`server keys` while the server runs) count within that
//! time.

use crate::db::Db;
pub use crate::db::KeyInfo;
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

/// The prefix of every key, so that a key pasted somewhere it should not be is known for
/// what it is.
pub const KEY_PREFIX: &str = "pmk_";
/// How long a looked-up key is trusted before the database is asked again.
pub const CACHE_TTL: Duration = Duration::from_secs(30);
/// Longest key name.
pub const MAX_NAME: usize = 64;
/// Most keys the cache remembers (unknown keys are not remembered).
const MAX_CACHED: usize = 100_000;
/// The permission to name HTTP seats: matches, ladder entrants and `vs:` opponents at a
/// URL the server calls (see `crate::http_seat`, which checks it).
pub const HTTP_SEATS: &str = "http_seats";
/// What the operator may let a key do besides playing. Read from the table on each use,
/// so a change counts at once.
pub const PERMISSIONS: &[&str] = &[HTTP_SEATS];

/// Where a key came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// `POST /admin/keys`.
    Admin,
    /// `server keys create`.
    Cli,
    /// `POST /keys` (`--open-registration`).
    Registration,
}

impl Origin {
    fn as_str(self) -> &'static str {
        match self {
            Origin::Admin => "admin",
            Origin::Cli => "cli",
            Origin::Registration => "registration",
        }
    }
}

/// Why a key could not be made or revoked.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("key name '{0}': expected 1 to {MAX_NAME} of A-Z a-z 0-9 _ . -")]
    BadName(String),
    #[error("a key named '{0}' exists")]
    Taken(String),
    #[error("no active key named '{0}'")]
    Unknown(String),
    #[error("unknown permission '{0}' (permissions are {list})", list = PERMISSIONS.join(", "))]
    BadPermission(String),
    #[error("the database: {0:#}")]
    Db(anyhow::Error),
}

/// A fresh key.
pub fn new_key() -> String {
    let bytes: [u8; 32] = rand::random();
    format!("{KEY_PREFIX}{}", hex(&bytes))
}

/// `bytes` in lowercase hex (every key, token and hash the server shows or keeps).
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(DIGITS[usize::from(b >> 4)] as char);
        s.push(DIGITS[usize::from(b & 15)] as char);
    }
    s
}

/// The SHA-256 of `key`, in hex, as the table keeps it (every request with a key hashes
/// it). Keys are 256 random bits, so a fast hash is enough: there is no dictionary to try.
pub fn hash(key: &str) -> String {
    hex(&Sha256::digest(key.as_bytes()))
}

/// Checks a key name: what owners show, so plain characters only.
pub fn check_name(name: &str) -> Result<(), KeyError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(KeyError::BadName(name.chars().take(MAX_NAME + 8).collect()))
    }
}

/// The keys of the database, looked up through a cache.
pub struct Keys {
    db: Db,
    /// Key hash → (name, when read from the table).
    cache: RwLock<HashMap<String, (Arc<str>, Instant)>>,
}

impl Keys {
    /// The keys of `db`.
    pub fn new(db: Db) -> Keys {
        Keys {
            db,
            cache: RwLock::new(HashMap::new()),
        }
    }

    /// The name of the key `key` if the cache knows it (read from the table less than
    /// [`CACHE_TTL`] ago): no database work.
    pub fn cached(&self, key: &str) -> Option<Arc<str>> {
        if !key.starts_with(KEY_PREFIX) {
            return None;
        }
        let cache = self.read_cache();
        let (name, read) = cache.get(&hash(key))?;
        (read.elapsed() < CACHE_TTL).then(|| name.clone())
    }

    /// The name of the key `key` as the table has it now (remembered in the cache).
    pub async fn fetch(&self, key: &str) -> anyhow::Result<Option<Arc<str>>> {
        if !key.starts_with(KEY_PREFIX) {
            return Ok(None);
        }
        let h = hash(key);
        let name = self.db.key_name(&h).await?;
        let mut cache = self.cache.write().unwrap_or_else(|e| e.into_inner());
        match &name {
            Some(n) => {
                if cache.len() >= MAX_CACHED {
                    cache.clear();
                }
                let n: Arc<str> = n.as_str().into();
                cache.insert(h, (n.clone(), Instant::now()));
                Ok(Some(n))
            }
            None => {
                cache.remove(&h);
                Ok(None)
            }
        }
    }

    /// Makes key `name` (from `origin`); answers the key.
    pub async fn create(&self, name: &str, origin: Origin) -> Result<String, KeyError> {
        check_name(name)?;
        let key = new_key();
        let added = self
            .db
            .insert_key(name, &hash(&key), origin.as_str())
            .await
            .map_err(KeyError::Db)?;
        if !added {
            return Err(KeyError::Taken(name.to_string()));
        }
        Ok(key)
    }

    /// Revokes key `name`; requests with it are refused at once on this server (on other
    /// replicas and processes within [`CACHE_TTL`]).
    pub async fn revoke(&self, name: &str) -> Result<(), KeyError> {
        if !self.db.revoke_key(name).await.map_err(KeyError::Db)? {
            return Err(KeyError::Unknown(name.to_string()));
        }
        self.cache
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|_, (kept, _)| &**kept != name);
        Ok(())
    }

    /// Gives key `name` exactly `permissions` (each one of [`PERMISSIONS`]; none takes
    /// them all away); answers them, sorted and without repeats.
    pub async fn set_permissions(
        &self,
        name: &str,
        permissions: &[String],
    ) -> Result<Vec<String>, KeyError> {
        let mut set: Vec<String> = Vec::with_capacity(permissions.len());
        for p in permissions {
            if !PERMISSIONS.contains(&p.as_str()) {
                return Err(KeyError::BadPermission(p.chars().take(64).collect()));
            }
            if !set.contains(p) {
                set.push(p.clone());
            }
        }
        set.sort();
        let found = self.db.set_key_permissions(name, &set).await;
        if !found.map_err(KeyError::Db)? {
            return Err(KeyError::Unknown(name.to_string()));
        }
        Ok(set)
    }

    /// Every key, by name.
    pub async fn list(&self) -> anyhow::Result<Vec<KeyInfo>> {
        self.db.list_keys().await
    }

    /// Closes the database under the keys (a tool's, when it is done).
    pub async fn close(&self) -> anyhow::Result<()> {
        self.db.close().await
    }

    fn read_cache(&self) -> std::sync::RwLockReadGuard<'_, HashMap<String, (Arc<str>, Instant)>> {
        self.cache.read().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn keys_are_stored_hashed_found_by_hash_and_revoked() {
        let dir = tempfile::tempdir().unwrap();
        let at = crate::db::Location::Sqlite(dir.path().join("k.db"));
        let keys = Keys::new(Db::open(&at, "test").await.unwrap());
        let key = keys.create("alice", Origin::Cli).await.unwrap();
        assert!(key.starts_with(KEY_PREFIX) && key.len() == KEY_PREFIX.len() + 64);
        // Only the hash is kept: the table answers by hash, not by key.
        assert_eq!(keys.db.key_name(&key).await.unwrap(), None);
        assert_eq!(
            keys.db.key_name(&hash(&key)).await.unwrap().as_deref(),
            Some("alice")
        );
        assert_eq!(keys.cached(&key), None, "not looked up yet");
        assert_eq!(keys.fetch(&key).await.unwrap().as_deref(), Some("alice"));
        assert_eq!(keys.cached(&key).as_deref(), Some("alice"));
        assert!(matches!(
            keys.create("alice", Origin::Admin).await,
            Err(KeyError::Taken(_))
        ));
        assert!(matches!(
            keys.create("a b", Origin::Admin).await,
            Err(KeyError::BadName(_))
        ));
        keys.revoke("alice").await.unwrap();
        assert_eq!(keys.cached(&key), None, "revoked here: dropped at once");
        assert_eq!(keys.fetch(&key).await.unwrap(), None);
        assert!(matches!(
            keys.revoke("alice").await,
            Err(KeyError::Unknown(_))
        ));
        assert!(matches!(
            keys.set_permissions("alice", &["http_seats".into()]).await,
            Err(KeyError::Unknown(_))
        ));
        let listed = keys.list().await.unwrap();
        assert_eq!(listed.len(), 1);
        assert_eq!(listed[0].origin, "cli");
        assert!(listed[0].revoked_at_ms.is_some());
    }

    #[test]
    fn the_hash_is_sha256_in_hex() {
        assert_eq!(
            hash("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn names_are_plain() {
        for bad in ["", "a b", "a:b", "ü", &"x".repeat(MAX_NAME + 1)] {
            assert!(check_name(bad).is_err(), "{bad:?}");
        }
        check_name("bot-1.v2_x").unwrap();
    }
}
