//! The first layer of every request: who sends it ([`Client`]) and whether its rate
//! allows it. A client is the operator when it sends the admin token, a key's holder when
//! it sends a key (`Authorization: Bearer KEY`, or `?key=KEY` for WebSocket clients that
//! cannot set headers), and otherwise anonymous, counted by its address: the peer's, or
//! for a request from a `--trusted-proxy` the last address of its `X-Forwarded-For`.
//!
//! An unknown or revoked key is refused (401) rather than treated as anonymous, so that a
//! client learns its key is wrong. With `--anonymous deny`, anonymous clients may only
//! read (GET and HEAD, but not the WebSocket upgrade) and register a key.
//! Refused requests' bodies are dropped unread ([`discard_body`]).

use crate::access::{counted_address, same_secret, Client};
use crate::config::Anonymous;
use crate::http::api::{discard_body, error_response, ApiError};
use crate::AppState;
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::Next;
use axum::response::Response;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;

/// The metrics label of the requests this layer refuses.
const ROUTE: &str = "identify";

/// Names the client of `request` and counts it against its rate; refuses it otherwise.
pub async fn identify(
    State(s): State<Arc<AppState>>,
    mut request: Request,
    next: Next,
) -> Response {
    // What is needed is taken out first: the request cannot be borrowed across the key's
    // lookup (its body is not `Sync`).
    let client = match known_or_key(&s, &request) {
        Ok(Ok(client)) => client,
        Ok(Err((key, field, ip))) => match s.keys.cached(&key) {
            Some(name) => Client::Key(name),
            // A key the cache does not know costs a database look-up: an address that
            // sent too many unknown keys is refused before it does, so that made-up keys
            // cannot flood the database.
            None => match s.quotas.check_guessing(ip) {
                Err(over) => return refuse(&s, request, over.into()),
                Ok(()) => match fetch(&s, &key, field, ip).await {
                    Ok(client) => client,
                    Err(e) => return refuse(&s, request, e),
                },
            },
        },
        Err(e) => return refuse(&s, request, e),
    };
    if let Err(over) = s.quotas.check_rate(&client) {
        return refuse(&s, request, over.into());
    }
    request.extensions_mut().insert(client);
    next.run(request).await
}

fn refuse(s: &AppState, request: Request, e: ApiError) -> Response {
    discard_body(request, s.config.max_frame_bytes);
    error_response(&s.metrics, ROUTE, e)
}

/// The holder of `key` (sent in `field` from `ip`), as the database says; an unknown key
/// counts against the address's budget of them.
async fn fetch(
    s: &AppState,
    key: &str,
    field: &'static str,
    ip: IpAddr,
) -> Result<Client, ApiError> {
    match s.keys.fetch(key).await {
        Ok(Some(name)) => Ok(Client::Key(name)),
        Ok(None) => {
            s.quotas.wrong_key(ip);
            Err(ApiError::new(StatusCode::UNAUTHORIZED, "unknown or revoked API key").at(field))
        }
        Err(e) => Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("cannot check the API key now: {e:#}"),
        )),
    }
}

/// A key a request sends: the key, where it was sent, and the sender's address.
type SentKey = (String, &'static str, IpAddr);

/// The client of `request` when it is known without the keys (the operator, or anonymous),
/// or else the key it sends.
fn known_or_key(s: &AppState, request: &Request) -> Result<Result<Client, SentKey>, ApiError> {
    let ip = address(s, request)?;
    let Some((key, field)) = credential(request) else {
        return anonymous(s, request, ip).map(Ok);
    };
    if s.config.admin_token().is_some_and(|t| same_secret(t, key)) {
        return Ok(Ok(Client::Admin));
    }
    // The admin routes judge their own token: a wrong one is theirs to answer.
    if request.uri().path().starts_with("/admin/") {
        return Ok(Ok(Client::Anonymous(ip)));
    }
    Ok(Err((key.to_string(), field, ip)))
}

/// An anonymous client at `ip`, if anonymous clients may send `request`.
fn anonymous(s: &AppState, request: &Request, ip: IpAddr) -> Result<Client, ApiError> {
    let reads = matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    ) && !request.headers().contains_key(header::UPGRADE);
    let registers = request.uri().path() == "/keys";
    if s.config.anonymous == Anonymous::Deny && !reads && !registers {
        return Err(ApiError::new(
            StatusCode::UNAUTHORIZED,
            "this server plays only with an API key: send Authorization: Bearer KEY \
             (or ?key=KEY on a WebSocket)",
        ));
    }
    Ok(Client::Anonymous(ip))
}

/// The client's address: the peer's, or what a trusted proxy says it forwards for; an
/// IPv6 address by its /64 ([`counted_address`]).
fn address(s: &AppState, request: &Request) -> Result<IpAddr, ApiError> {
    let peer = request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip())
        .ok_or_else(|| ApiError::internal("the connection's address is unknown"))?;
    let ip = if s.config.trusted_proxies.contains(&peer) {
        forwarded_for(request.headers()).unwrap_or(peer)
    } else {
        peer
    };
    Ok(counted_address(ip))
}

/// The last address of `X-Forwarded-For`: the one the trusted proxy itself added.
fn forwarded_for(headers: &HeaderMap) -> Option<IpAddr> {
    let last = headers.get_all("x-forwarded-for").iter().next_back()?;
    last.to_str().ok()?.rsplit(',').next()?.trim().parse().ok()
}

/// The key or token a request carries, with where it was (`Authorization` or `key`).
fn credential(request: &Request) -> Option<(&str, &'static str)> {
    if let Some(v) = request.headers().get(header::AUTHORIZATION) {
        let v = v.to_str().ok()?;
        let (scheme, token) = v.split_once(' ')?;
        return scheme
            .eq_ignore_ascii_case("bearer")
            .then(|| (token.trim(), "Authorization"));
    }
    let query = request.uri().query()?;
    query
        .split('&')
        .find_map(|kv| kv.strip_prefix("key="))
        .filter(|k| !k.is_empty())
        .map(|k| (k, "key"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn credentials_come_from_the_header_or_the_query() {
        let r = |uri: &str, auth: Option<&str>| {
            let mut b = Request::builder().uri(uri);
            if let Some(a) = auth {
                b = b.header(header::AUTHORIZATION, a);
            }
            b.body(axum::body::Body::empty()).unwrap()
        };
        let req = r("/", Some("Bearer pmk_x"));
        assert_eq!(credential(&req), Some(("pmk_x", "Authorization")));
        let req = r("/", Some("bearer  pmk_y "));
        assert_eq!(credential(&req), Some(("pmk_y", "Authorization")));
        let req = r("/?room=a&key=pmk_z", None);
        assert_eq!(credential(&req), Some(("pmk_z", "key")));
        assert_eq!(credential(&r("/?key=", None)), None);
        assert_eq!(credential(&r("/", Some("Basic abc"))), None);
        assert_eq!(credential(&r("/", None)), None);
    }

    #[test]
    fn forwarded_for_takes_the_last_address() {
        let mut h = HeaderMap::new();
        h.append("x-forwarded-for", "1.1.1.1, 2.2.2.2".parse().unwrap());
        assert_eq!(forwarded_for(&h), "2.2.2.2".parse().ok());
        h.append("x-forwarded-for", "3.3.3.3".parse().unwrap());
        assert_eq!(forwarded_for(&h), "3.3.3.3".parse().ok());
        h.insert("x-forwarded-for", "nonsense".parse().unwrap());
        assert_eq!(forwarded_for(&h), None);
    }
}
