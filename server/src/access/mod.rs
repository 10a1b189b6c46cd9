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

use std::net::{IpAddr, Ipv6Addr};
use std::sync::Arc;

/// The caller of a request, put in its extensions by [`crate::http::identify`].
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

/// The address a client without a key is counted under (its connections and its
/// quotas): an IPv4 address (also when mapped into IPv6), or the /64 network of an IPv6
/// address, since one host commonly holds a whole /64.
pub fn counted_address(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V4(_) => ip,
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let s = v6.segments();
                IpAddr::V6(Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
            }
        },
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
    fn ipv6_counts_by_its_64_network_and_mapped_ipv4_as_ipv4() {
        let a: IpAddr = "2001:db8:1:2:aaaa::1".parse().unwrap();
        let b: IpAddr = "2001:db8:1:2:bbbb::9".parse().unwrap();
        let c: IpAddr = "2001:db8:1:3::1".parse().unwrap();
        assert_eq!(counted_address(a), counted_address(b));
        assert_ne!(counted_address(a), counted_address(c));
        let mapped: IpAddr = "::ffff:10.0.0.7".parse().unwrap();
        assert_eq!(
            counted_address(mapped),
            "10.0.0.7".parse::<IpAddr>().unwrap()
        );
    }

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
