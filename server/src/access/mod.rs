//! Who is calling, and what each caller may hold.
//!
//! - [`Client`]: the caller of a request — the operator (the admin token), the holder of an
//!   API key, or an anonymous client counted by its IP address.
//! - [`keys`]: API keys: made by the operator or by self-registration, stored hashed.
//! - [`quota`]: per-client request rates and the resources a client holds at once.
//!
//! [`crate::http::identify`] is the layer that names every request's client. Everything a
//! client can make the server hold is counted against its owner string
//! ([`Client::owner`]), which is also what the database records as a match's or an
//! entrant's owner; answers show only [`crate::db::display_owner`] of it.

pub mod keys;
pub mod quota;

use std::net::IpAddr;
use std::sync::Arc;

/// The caller of a request, put in its extensions by [`identify`].
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Client {
    /// Sent the admin token: no quotas.
    Admin,
    /// Sent a valid API key, by the key's name.
    Key(Arc<str>),
    /// Sent no key; counted by address.
    Anonymous(IpAddr),
}

impl Client {
    /// What the quotas count and the database records as the owner: `admin`,
    /// `key:NAME` or `ip:ADDR`.
    pub fn owner(&self) -> String {
        match self {
            Client::Admin => "admin".to_string(),
            Client::Key(name) => format!("key:{name}"),
            Client::Anonymous(ip) => format!("ip:{ip}"),
        }
    }

    /// Whether it sent no key.
    pub fn is_anonymous(&self) -> bool {
        matches!(self, Client::Anonymous(_))
    }
}

/// Compares secrets (tokens, keys) in time that does not depend on where they first
/// differ.
pub fn same_secret(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::display_owner;

    #[test]
    fn owners_show_names_and_never_addresses() {
        let key = Client::Key("alice".into());
        let anon = Client::Anonymous("10.1.2.3".parse().unwrap());
        assert_eq!(key.owner(), "key:alice");
        assert_eq!(anon.owner(), "ip:10.1.2.3");
        assert_eq!(display_owner(&key.owner()), "alice");
        assert_eq!(display_owner(&anon.owner()), "anonymous");
        assert_eq!(display_owner(&Client::Admin.owner()), "admin");
        assert!(same_secret("abc", "abc") && !same_secret("abc", "abd"));
        assert!(!same_secret("abc", "ab"));
    }
}
