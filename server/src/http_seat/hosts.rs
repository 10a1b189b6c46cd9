//! Which hosts HTTP seats may call (`--http-seat-hosts`) and which addresses they may
//! reach: the operator lists hosts (`host` or `host:port`); a URL is called only when its
//! host (and port) is listed, and only at addresses that are public, or that the list
//! names itself as an IP address. Loopback, private, link-local and the other special
//! ranges are refused unless listed so, and the check is made on the addresses a name
//! resolves to, so a listed name that points at `127.0.0.1` reaches nothing.

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};

/// One entry of `--http-seat-hosts`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Entry {
    /// A DNS name (lowercase) or an IP address as written.
    host: String,
    /// `None`: any port of that host.
    port: Option<u16>,
    /// The host as an address, when it is one.
    ip: Option<IpAddr>,
}

/// The hosts HTTP seats may call; empty unless the operator lists some.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HostList {
    entries: Vec<Entry>,
}

/// Splits `host[:port]` or `[v6][:port]`; the host lowercased, IPv6 without brackets.
pub fn split_host_port(s: &str) -> Result<(String, Option<u16>), String> {
    let (host, port) = if let Some(rest) = s.strip_prefix('[') {
        let (host, after) = rest
            .split_once(']')
            .ok_or_else(|| format!("'{s}': an IPv6 address needs its closing ']'"))?;
        let port = match after {
            "" => None,
            p => Some(
                p.strip_prefix(':')
                    .ok_or_else(|| format!("'{s}': expected ':PORT' after ']'"))?,
            ),
        };
        if host.parse::<Ipv6Addr>().is_err() {
            return Err(format!("'{host}' is not an IPv6 address"));
        }
        (host, port)
    } else {
        match s.rsplit_once(':') {
            Some((h, p)) => (h, Some(p)),
            None => (s, None),
        }
    };
    let port = match port {
        None => None,
        Some(p) => Some(
            p.parse::<u16>()
                .ok()
                .filter(|&p| p != 0)
                .ok_or_else(|| format!("'{p}' is not a port 1..=65535"))?,
        ),
    };
    let host = host.to_ascii_lowercase();
    let name_ok = !host.is_empty()
        && host.len() <= 253
        && host
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.' || b == b':');
    if !name_ok {
        return Err(format!(
            "'{host}' is not a host: expected a DNS name or an IP address"
        ));
    }
    if host.contains(':') && host.parse::<Ipv6Addr>().is_err() {
        return Err(format!("'{s}' is not HOST or HOST:PORT"));
    }
    Ok((host, port))
}

impl HostList {
    /// The list of `--http-seat-hosts`: entries `host` or `host:port` (`[v6]:port` for
    /// IPv6), blank ones skipped.
    pub fn parse<S: AsRef<str>>(entries: &[S]) -> Result<HostList, String> {
        let mut out = Vec::new();
        for e in entries {
            let e = e.as_ref().trim();
            if e.is_empty() {
                continue;
            }
            let (host, port) = split_host_port(e)?;
            out.push(Entry {
                ip: host.parse().ok(),
                host,
                port,
            });
        }
        Ok(HostList { entries: out })
    }

    /// Whether no host is listed (every HTTP seat is refused).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Whether `host` (lowercase, IPv6 without brackets) at `port` is listed.
    pub fn lists(&self, host: &str, port: u16) -> bool {
        self.entries
            .iter()
            .any(|e| e.host == host && e.port.is_none_or(|p| p == port))
    }

    /// Why a seat may not be called at address `ip` (port `port`), if it may not: the
    /// address is in a special range and the list does not name it.
    pub fn refuses(&self, ip: IpAddr, port: u16) -> Option<String> {
        let kind = special_range(ip)?;
        let named = self.entries.iter().any(|e| {
            e.ip.is_some_and(|listed| canonical(listed) == canonical(ip))
                && e.port.is_none_or(|p| p == port)
        });
        (!named).then(|| {
            format!(
                "{ip} is a {kind} address, called only when --http-seat-hosts lists the \
                 address itself (e.g. --http-seat-hosts {ip}:{port})"
            )
        })
    }
}

/// An IPv4 address mapped into IPv6 as that IPv4 address (`::ffff:127.0.0.1` is loopback).
fn canonical(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    }
}

/// The kind of special range `ip` is in (anything but the public internet), if any.
pub fn special_range(ip: IpAddr) -> Option<&'static str> {
    match canonical(ip) {
        IpAddr::V4(v4) => special_v4(v4),
        IpAddr::V6(v6) => special_v6(v6),
    }
}

fn special_v4(ip: Ipv4Addr) -> Option<&'static str> {
    let [a, b, c, _] = ip.octets();
    Some(if ip.is_loopback() {
        "loopback"
    } else if ip.is_private() {
        "private"
    } else if ip.is_link_local() {
        "link-local"
    } else if ip.is_unspecified() || a == 0 {
        "unspecified ('this network')"
    } else if a == 100 && (64..128).contains(&b) {
        "shared (carrier-grade NAT)"
    } else if ip.is_multicast() || ip.is_broadcast() || a >= 240 {
        "multicast, broadcast or reserved"
    } else if ip.is_documentation() || (a == 198 && (b == 18 || b == 19)) {
        "documentation or benchmarking"
    } else if a == 192 && b == 0 && c == 0 {
        "IETF protocol assignments"
    } else {
        return None;
    })
}

fn special_v6(ip: Ipv6Addr) -> Option<&'static str> {
    let s = ip.segments();
    Some(if ip.is_loopback() {
        "loopback"
    } else if ip.is_unspecified() {
        "unspecified"
    } else if (s[0] & 0xfe00) == 0xfc00 {
        "unique-local (private)"
    } else if (s[0] & 0xffc0) == 0xfe80 {
        "link-local"
    } else if ip.is_multicast() {
        "multicast"
    } else if s[0] == 0x2001 && s[1] == 0x0db8 {
        "documentation"
    } else if s[0] == 0x0064 && s[1] == 0xff9b {
        // NAT64 reaches IPv4 addresses, private ones included.
        "NAT64"
    } else if s[0] == 0x2002 {
        "6to4"
    } else if s[..6] == [0; 6] {
        "IPv4-compatible"
    } else {
        return None;
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_are_hosts_with_or_without_ports() {
        let l =
            HostList::parse(&["127.0.0.1", " agents.Example.org:10080 ", "", "[::1]:9"]).unwrap();
        assert!(l.lists("127.0.0.1", 1) && l.lists("127.0.0.1", 10080));
        assert!(l.lists("agents.example.org", 10080));
        assert!(!l.lists("agents.example.org", 10081));
        assert!(l.lists("::1", 9) && !l.lists("::1", 10));
        assert!(!l.lists("example.org", 10080));
        assert!(HostList::parse::<&str>(&[]).unwrap().is_empty());
        for bad in [
            "a b", "h:0", "h:99999", "[::1", "[zz]:1", "h:x", "a/b:1", "1:2:3",
        ] {
            assert!(HostList::parse(&[bad]).is_err(), "{bad}");
        }
    }

    #[test]
    fn special_ranges_are_refused_unless_the_address_itself_is_listed() {
        let l = HostList::parse(&["localhost", "10.1.2.3:80", "agents.example.org"]).unwrap();
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        for (addr, kind) in [
            ("127.0.0.1", "loopback"),
            ("::1", "loopback"),
            ("::ffff:127.0.0.1", "loopback"),
            ("10.0.0.1", "private"),
            ("172.16.5.5", "private"),
            ("192.168.1.1", "private"),
            ("169.254.169.254", "link-local"),
            ("fe80::1", "link-local"),
            ("fd00::1", "unique-local"),
            ("0.0.0.0", "unspecified"),
            ("100.64.0.1", "carrier-grade"),
            ("64:ff9b::a00:1", "NAT64"),
        ] {
            let why = l.refuses(ip(addr), 80).unwrap_or_default();
            assert!(why.contains(kind), "{addr}: {why}");
        }
        assert_eq!(l.refuses(ip("93.184.216.34"), 80), None, "public");
        assert_eq!(l.refuses(ip("2606:4700::1"), 80), None, "public v6");
        assert_eq!(l.refuses(ip("10.1.2.3"), 80), None, "listed itself");
        assert!(
            l.refuses(ip("10.1.2.3"), 81).is_some(),
            "listed with another port"
        );
        // A listed name does not open the loopback range it resolves to.
        assert!(l.lists("localhost", 5) && l.refuses(ip("127.0.0.1"), 5).is_some());
    }
}
