//! Quotas: how fast each client may send requests, and how much of what the server has
//! for everyone one client may hold at once — WebSocket connections, matches waiting for
//! players, running matches, `/act` sessions and ladder entrants. API keys and anonymous
//! clients (counted per IP address) have their own limits, each a flag (see
//! [`crate::config`]). The operator's admin token has none.
//!
//! Rates are counted by `governor`'s keyed GCRA limiters; held resources by [`Hold`]s,
//! which give their place back when dropped, however the holder ends (a match that
//! finishes or is aborted, a session swept, a socket closed). Ladder entrants live in the
//! database and are counted there (see [`crate::ladder`]).
//!
//! With replicas on one PostgreSQL database, the per-key quotas of what lasts — waiting
//! and running matches — are counted in the database too ([`Quotas::hold_shared`]), so a
//! client gets its limit across all replicas, not on each. Request rates, sockets and
//! `/act` sessions are counted by each replica: they are held by one process.

use super::Client;
use crate::config::QuotaLimits;
use crate::db::Db;
use crate::faults::lock;
use governor::clock::{Clock, DefaultClock};
use governor::{DefaultDirectRateLimiter, DefaultKeyedRateLimiter, Quota};
use std::collections::HashMap;
use std::net::IpAddr;
use std::num::NonZeroU32;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What a client holds, one count each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Resource {
    Sockets,
    WaitingMatches,
    RunningMatches,
    ActSessions,
}

impl Resource {
    /// The quota's name, as answers name it.
    pub fn quota(self) -> &'static str {
        match self {
            Resource::Sockets => "sockets",
            Resource::WaitingMatches => "waiting_matches",
            Resource::RunningMatches => "running_matches",
            Resource::ActSessions => "act_sessions",
        }
    }

    fn limit(self, l: &QuotaLimits) -> usize {
        match self {
            Resource::Sockets => l.sockets,
            Resource::WaitingMatches => l.waiting_matches,
            Resource::RunningMatches => l.running_matches,
            Resource::ActSessions => l.act_sessions,
        }
    }
}

/// A refusal: the quota that is full, its limit, and when to try again.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("over quota {quota}: {why}")]
pub struct OverQuota {
    /// The quota's name (`rate`, `sockets`, ..., `ladder_entrants`).
    pub quota: &'static str,
    pub why: String,
    /// Seconds until the client may try again.
    pub retry_after_s: u64,
}

impl OverQuota {
    /// A held-resource quota of `limit` that is full for `client`.
    pub fn full(quota: &'static str, limit: usize, client: &Client) -> OverQuota {
        let whose = if client.is_anonymous() {
            "this address without an API key"
        } else {
            "this API key"
        };
        OverQuota {
            quota,
            why: format!("{whose} may have {limit} at once"),
            retry_after_s: 5,
        }
    }
}

type Counts = Mutex<HashMap<(String, Resource), usize>>;

/// Every client's rate and holdings.
pub struct Quotas {
    key: QuotaLimits,
    anonymous: QuotaLimits,
    key_rate: Option<DefaultKeyedRateLimiter<Client>>,
    anonymous_rate: Option<DefaultKeyedRateLimiter<Client>>,
    /// Self-registrations per address, and in all (ten times as many).
    registrations: Option<(DefaultKeyedRateLimiter<Client>, DefaultDirectRateLimiter)>,
    /// Unknown keys per address ([`WRONG_KEYS_PER_MINUTE`]), and the addresses refused
    /// for sending too many, until when.
    wrong_keys: DefaultKeyedRateLimiter<IpAddr>,
    guessing: Mutex<HashMap<IpAddr, Instant>>,
    held: Arc<Counts>,
    /// The database that counts the shared quotas, when replicas share one.
    shared: Option<Db>,
}

/// Why [`Quotas::hold_shared`] refused.
#[derive(Debug, thiserror::Error)]
pub enum HoldError {
    #[error("{0}")]
    Over(OverQuota),
    /// The database that counts it across replicas did not answer.
    #[error("the quota count across replicas is unavailable: {0:#}")]
    Unavailable(anyhow::Error),
}

/// Unknown or revoked keys one address may send per minute: each costs a database
/// look-up (a key the cache does not know), so past these the address's requests with
/// keys the cache does not know are refused (429, `"quota": "wrong_keys"`) until the
/// minute's budget refills.
pub const WRONG_KEYS_PER_MINUTE: u32 = 10;

/// One resource held by one client: given back when dropped.
pub struct Hold {
    counts: Arc<Counts>,
    owner: String,
    resource: Resource,
    /// Its place in the database's count (replicas), given back when dropped too.
    shared: Option<(Db, i64)>,
}

impl std::fmt::Debug for Hold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Hold({} {:?})", self.owner, self.resource)
    }
}

impl Hold {
    /// This place given back for one of `resource`, taken whatever the client holds of it:
    /// for what was allowed under another quota (a waiting match that starts running).
    pub fn into_resource(mut self, resource: Resource) -> Hold {
        let shared = self.shared.take();
        if let Some((db, id)) = shared.clone() {
            spawn_db(async move { db.move_hold(id, resource.quota()).await });
        }
        let next = Hold {
            counts: self.counts.clone(),
            owner: self.owner.clone(),
            resource,
            shared,
        };
        let mut counts = lock(&self.counts);
        *counts.entry((next.owner.clone(), resource)).or_insert(0) += 1;
        drop(counts);
        // `self` is dropped here, giving back the old place.
        next
    }
}

/// Runs a database update of a hold in the background: a hold is given back from `Drop`,
/// which cannot wait. Outside a runtime (the process is ending) there is nothing to do:
/// the replica's places are freed when it is found dead or starts again.
fn spawn_db(f: impl std::future::Future<Output = anyhow::Result<()>> + Send + 'static) {
    static FAILED: crate::faults::LogThrottle =
        crate::faults::LogThrottle::new(crate::faults::LOG_INTERVAL);
    if let Ok(rt) = tokio::runtime::Handle::try_current() {
        rt.spawn(async move {
            if let Err(e) = f.await {
                crate::error_throttled!(FAILED, "a shared quota place: {e:#}");
            }
        });
    }
}

impl Drop for Hold {
    fn drop(&mut self) {
        if let Some((db, id)) = self.shared.take() {
            spawn_db(async move { db.release_hold(id).await });
        }
        let mut counts = lock(&self.counts);
        let k = (std::mem::take(&mut self.owner), self.resource);
        if let Some(n) = counts.get_mut(&k) {
            *n -= 1;
            if *n == 0 {
                counts.remove(&k);
            }
        }
    }
}

fn limiter(l: &QuotaLimits) -> Option<DefaultKeyedRateLimiter<Client>> {
    let rate = NonZeroU32::new(l.rate)?;
    let burst = NonZeroU32::new(l.burst.max(l.rate)).unwrap_or(rate);
    Some(DefaultKeyedRateLimiter::keyed(
        Quota::per_second(rate).allow_burst(burst),
    ))
}

impl Quotas {
    /// Quotas with `key`'s limits for API keys and `anonymous`'s per address, and
    /// `registrations_per_hour` self-registered keys per address (0: none).
    pub fn new(key: QuotaLimits, anonymous: QuotaLimits, registrations_per_hour: u32) -> Quotas {
        let registrations = NonZeroU32::new(registrations_per_hour).map(|n| {
            let all = n.saturating_mul(NonZeroU32::new(10).expect("ten"));
            (
                DefaultKeyedRateLimiter::keyed(Quota::per_hour(n)),
                DefaultDirectRateLimiter::direct(Quota::per_hour(all)),
            )
        });
        Quotas {
            key_rate: limiter(&key),
            anonymous_rate: limiter(&anonymous),
            registrations,
            wrong_keys: DefaultKeyedRateLimiter::keyed(Quota::per_minute(
                NonZeroU32::new(WRONG_KEYS_PER_MINUTE).expect("not zero"),
            )),
            guessing: Mutex::default(),
            key,
            anonymous,
            held: Arc::default(),
            shared: None,
        }
    }

    /// These quotas, counting waiting and running matches in `db` when replicas share it.
    pub fn shared_in(mut self, db: &Db) -> Quotas {
        self.shared = db.replicated().then(|| db.clone());
        self
    }

    /// Refuses an address that sent too many unknown keys lately, before its next key
    /// that the cache does not know costs a database look-up.
    pub fn check_guessing(&self, ip: IpAddr) -> Result<(), OverQuota> {
        let guessing = lock(&self.guessing);
        match guessing.get(&ip) {
            Some(until) if *until > Instant::now() => Err(OverQuota {
                quota: "wrong_keys",
                why: format!(
                    "more than {WRONG_KEYS_PER_MINUTE} unknown or revoked keys a minute \
                     from this address"
                ),
                retry_after_s: until
                    .saturating_duration_since(Instant::now())
                    .as_secs()
                    .max(1),
            }),
            _ => Ok(()),
        }
    }

    /// Counts an unknown or revoked key sent from `ip`; past the budget, the address is
    /// refused by [`Quotas::check_guessing`] until it refills.
    pub fn wrong_key(&self, ip: IpAddr) {
        if let Err(not_until) = self.wrong_keys.check_key(&ip) {
            let wait = not_until.wait_time_from(DefaultClock::default().now());
            let mut guessing = lock(&self.guessing);
            guessing.insert(ip, Instant::now() + wait);
        }
    }

    /// The limits `client` is under (`None`: the operator, unlimited).
    pub fn limits(&self, client: &Client) -> Option<&QuotaLimits> {
        match client {
            Client::Admin => None,
            Client::Key(_) => Some(&self.key),
            Client::Anonymous(_) => Some(&self.anonymous),
        }
    }

    /// Counts one request of `client` against its rate.
    pub fn check_rate(&self, client: &Client) -> Result<(), OverQuota> {
        let limiter = match client {
            Client::Admin => return Ok(()),
            Client::Key(_) => &self.key_rate,
            Client::Anonymous(_) => &self.anonymous_rate,
        };
        let Some(limiter) = limiter else {
            return Ok(());
        };
        // Keyed by the client itself: no string made per request.
        limiter.check_key(client).map_err(|not_until| {
            let wait = not_until.wait_time_from(DefaultClock::default().now());
            let rate = self.limits(client).map_or(0, |l| l.rate);
            OverQuota {
                quota: "rate",
                why: format!("more than {rate} requests per second"),
                retry_after_s: wait.as_secs_f64().ceil().max(1.0) as u64,
            }
        })
    }

    /// Counts one self-registration of a key from `client` (per address, and in all).
    pub fn check_registration(&self, client: &Client) -> Result<(), OverQuota> {
        let Some((per_address, all)) = &self.registrations else {
            return Err(OverQuota {
                quota: "registrations",
                why: "self-registration takes no keys (--registrations-per-hour 0)".into(),
                retry_after_s: 3600,
            });
        };
        let now = DefaultClock::default().now();
        let refused = |wait: Duration, whose: &str| OverQuota {
            quota: "registrations",
            why: format!("too many keys registered {whose} this hour"),
            retry_after_s: wait.as_secs().max(1),
        };
        per_address
            .check_key(client)
            .map_err(|n| refused(n.wait_time_from(now), "from this address"))?;
        all.check()
            .map_err(|n| refused(n.wait_time_from(now), "on this server"))
    }

    /// Takes one `resource` for `client`, unless it holds its limit already.
    pub fn hold(&self, client: &Client, resource: Resource) -> Result<Hold, OverQuota> {
        let limit = self
            .limits(client)
            .map_or(usize::MAX, |l| resource.limit(l));
        self.take(client, resource, limit)
            .ok_or_else(|| OverQuota::full(resource.quota(), limit, client))
    }

    fn take(&self, client: &Client, resource: Resource, limit: usize) -> Option<Hold> {
        let owner = client.owner();
        let mut counts = lock(&self.held);
        let n = counts.entry((owner.clone(), resource)).or_insert(0);
        if *n >= limit {
            return None;
        }
        *n += 1;
        Some(Hold {
            counts: self.held.clone(),
            owner,
            resource,
            shared: None,
        })
    }

    /// Takes one `resource` for `client` as [`Quotas::hold`] does, and with replicas also
    /// in the database's count, which holds the limit across all of them.
    pub async fn hold_shared(
        &self,
        client: &Client,
        resource: Resource,
    ) -> Result<Hold, HoldError> {
        let mut hold = self.hold(client, resource).map_err(HoldError::Over)?;
        let (Some(db), Some(limits)) = (&self.shared, self.limits(client)) else {
            return Ok(hold);
        };
        let limit = resource.limit(limits);
        match db.hold(&hold.owner, resource.quota(), limit).await {
            Ok(Some(id)) => {
                hold.shared = Some((db.clone(), id));
                Ok(hold)
            }
            Ok(None) => Err(HoldError::Over(OverQuota::full(
                resource.quota(),
                limit,
                client,
            ))),
            Err(e) => Err(HoldError::Unavailable(e)),
        }
    }

    /// How many of `resource` `client` holds.
    pub fn held(&self, client: &Client, resource: Resource) -> usize {
        let counts = lock(&self.held);
        counts
            .get(&(client.owner(), resource))
            .copied()
            .unwrap_or(0)
    }

    /// Forgets the rate state of clients quiet for a while, so that clients that come and
    /// go (many addresses) do not grow the limiters without bound.
    pub fn forget_quiet(&self) {
        let registrations = self
            .registrations
            .as_ref()
            .map(|(per_address, _)| per_address);
        for l in [
            self.key_rate.as_ref(),
            self.anonymous_rate.as_ref(),
            registrations,
        ]
        .into_iter()
        .flatten()
        {
            l.retain_recent();
            l.shrink_to_fit();
        }
        self.wrong_keys.retain_recent();
        let now = Instant::now();
        let mut guessing = lock(&self.guessing);
        guessing.retain(|_, until| *until > now);
    }
}

/// How often [`forget_quiet_clients`] runs.
const FORGET_EVERY: Duration = Duration::from_secs(60);

/// Runs [`Quotas::forget_quiet`] every minute, for as long as the server runs.
pub async fn forget_quiet_clients(quotas: Arc<Quotas>) {
    let mut every = tokio::time::interval(FORGET_EVERY);
    loop {
        every.tick().await;
        quotas.forget_quiet();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(rate: u32, n: usize) -> QuotaLimits {
        QuotaLimits {
            rate,
            burst: rate,
            sockets: n,
            waiting_matches: n,
            running_matches: n,
            act_sessions: n,
            ladder_entrants: n,
        }
    }

    #[test]
    fn holds_are_counted_per_owner_and_given_back_on_drop() {
        let q = Quotas::new(limits(0, 2), limits(0, 1), 0);
        let a = Client::Anonymous("10.0.0.1".parse().unwrap());
        let b = Client::Anonymous("10.0.0.2".parse().unwrap());
        let k = Client::Key("alice".into());
        let first = q.hold(&a, Resource::Sockets).unwrap();
        let e = q.hold(&a, Resource::Sockets).unwrap_err();
        assert_eq!(e.quota, "sockets");
        assert!(e.why.contains("without an API key"), "{e}");
        // Another address, another resource and a key are counted apart.
        let _b = q.hold(&b, Resource::Sockets).unwrap();
        let _s = q.hold(&a, Resource::ActSessions).unwrap();
        let _k1 = q.hold(&k, Resource::Sockets).unwrap();
        let _k2 = q.hold(&k, Resource::Sockets).unwrap();
        assert!(q.hold(&k, Resource::Sockets).is_err());
        let over = q.hold(&a, Resource::WaitingMatches).unwrap();
        let over = over.into_resource(Resource::Sockets);
        assert_eq!(q.held(&a, Resource::Sockets), 2, "moved past the limit");
        let moved = q.hold(&b, Resource::WaitingMatches).unwrap();
        let moved = moved.into_resource(Resource::RunningMatches);
        assert_eq!(q.held(&b, Resource::WaitingMatches), 0);
        assert_eq!(q.held(&b, Resource::RunningMatches), 1);
        drop(moved);
        assert_eq!(q.held(&b, Resource::RunningMatches), 0);
        drop(first);
        drop(over);
        assert_eq!(q.held(&a, Resource::Sockets), 0);
        q.hold(&a, Resource::Sockets).unwrap();
        for _ in 0..100 {
            drop(q.hold(&Client::Admin, Resource::RunningMatches).unwrap());
        }
    }

    #[test]
    fn rates_refuse_past_the_burst_and_say_when_to_retry() {
        let q = Quotas::new(limits(1000, 1), limits(2, 1), 0);
        let a = Client::Anonymous("10.0.0.1".parse().unwrap());
        assert!(q.check_rate(&a).is_ok());
        assert!(q.check_rate(&a).is_ok());
        let e = q.check_rate(&a).unwrap_err();
        assert_eq!(e.quota, "rate");
        assert!(e.retry_after_s >= 1);
        // Another address has its own budget; the operator has none to spend.
        assert!(q
            .check_rate(&Client::Anonymous("10.0.0.2".parse().unwrap()))
            .is_ok());
        for _ in 0..10 {
            assert!(q.check_rate(&Client::Admin).is_ok());
        }
        let off = Quotas::new(limits(0, 1), limits(0, 1), 2);
        for _ in 0..10_000 {
            assert!(off.check_rate(&a).is_ok());
        }
        // Two registrations an hour per address.
        assert!(off.check_registration(&a).is_ok());
        assert!(off.check_registration(&a).is_ok());
        assert_eq!(
            off.check_registration(&a).unwrap_err().quota,
            "registrations"
        );
        assert!(q.check_registration(&a).is_err(), "0 an hour takes none");
    }
}
