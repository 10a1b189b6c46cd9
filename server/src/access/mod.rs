//! Who is calling, and what each caller may hold.
//!
//! - [`Client`]: the caller of a request — the operator (the admin token), the holder of an
//!   API key, or an anonymous client counted by its IP address.
//! - [`keys`]: API keys: made by the operator or by self-registration, stored hashed.
//! - [`quota`]: per-client request rates and the resources a client holds at once.
//! - [`identify`]: the layer that names every request's client and applies its rate.
//!
//! Everything a client can make the server hold is counted against its owner string
//! ([`Client::owner`]), which is also what the database records as a match's or an
//! entrant's owner; answers show only [`display_owner`] of it.

pub mod identify;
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

/// An owner as answers show it: a key's name, `anonymous` (never the address) or `admin`.
pub fn display_owner(owner: &str) -> &str {
    match owner.split_once(':') {
        Some(("key", name)) => name,
        Some(("ip", _)) => "anonymous",
        _ => owner,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn owners_show_names_and_never_addresses() {
        let key = Client::Key("alice".into());
        let anon = Client::Anonymous("10.1.2.3".parse().unwrap());
        assert_eq!(key.owner(), "key:alice");
        assert_eq!(anon.owner(), "ip:10.1.2.3");
        assert_eq!(display_owner(&key.owner()), "alice");
        assert_eq!(display_owner(&anon.owner()), "anonymous");
        assert_eq!(display_owner(&Client::Admin.owner()), "admin");
    }
}
