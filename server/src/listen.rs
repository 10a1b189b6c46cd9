//! The listening sockets: accepting TCP connections on the main port and the agent ports,
//! the caps on open connections (in all and per IP address), TLS, the time a client has to
//! send a request head, and stopping (no more accepting, HTTP connections finishing what
//! they serve).
//!
//! Each accepted connection is counted by a `Guard` that travels inside the connection's
//! I/O object, so that it is freed exactly when the socket is dropped — when an HTTP
//! connection ends, and also when a connection upgraded to a WebSocket (whose I/O hyper
//! hands to the socket's own task) closes. A connection over a cap is answered with one
//! short write of a fixed HTTP response (TLS ports: closed at once, since answering would
//! take a handshake) and dropped: it is never read from and never waited on.
//!
//! Connections are served as HTTP/1.1 (as before with `axum::serve`): hyper's
//! `header_read_timeout` closes a connection whose request head is not complete in time,
//! and since hyper 1.x starts that timer again whenever a kept-alive connection goes idle,
//! the same timeout closes a connection that sends nothing at all, before its first request
//! or between two (checked by `tests/tests/abuse/connections.rs`). A WebSocket, once
//! upgraded, is no longer HTTP and is not subject to it.

use crate::metrics::{label, Metrics};
use axum::extract::ConnectInfo;
use axum::Router;
use hyper::body::Incoming;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto;
use hyper_util::service::TowerToHyperService;
use std::collections::HashMap;
use std::io;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio_rustls::TlsAcceptor;
use tower::ServiceExt;

/// How the sockets are served.
#[derive(Debug, Clone)]
pub struct Settings {
    /// How long a client has to send a whole request head (and to finish a TLS handshake).
    pub header_read_timeout: Duration,
    /// Most connections open at once on all ports.
    pub max_connections: usize,
    /// Most connections open at once from one address (IPv6: one /64 network).
    pub max_connections_per_ip: usize,
    /// The certificate and key to serve TLS with, if any.
    pub tls: Option<TlsFiles>,
}

/// PEM files of a certificate chain and its private key.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl TlsFiles {
    /// The files of `--tls-cert` and `--tls-key`: both or neither.
    pub fn from_flags(cert: Option<&Path>, key: Option<&Path>) -> anyhow::Result<Option<TlsFiles>> {
        match (cert, key) {
            (Some(cert), Some(key)) => Ok(Some(TlsFiles {
                cert: cert.to_path_buf(),
                key: key.to_path_buf(),
            })),
            (None, None) => Ok(None),
            (Some(_), None) => anyhow::bail!("--tls-cert needs --tls-key (the certificate's key)"),
            (None, Some(_)) => anyhow::bail!("--tls-key needs --tls-cert (the key's certificate)"),
        }
    }

    /// A TLS acceptor serving this certificate (HTTP/1.1 over ALPN), with the `ring`
    /// provider; a clear error for a file that cannot be read or holds no usable PEM.
    fn acceptor(&self) -> anyhow::Result<TlsAcceptor> {
        use rustls::pki_types::pem::PemObject;
        use rustls::pki_types::{CertificateDer, PrivateKeyDer};
        let cert_pem = std::fs::read(&self.cert)
            .map_err(|e| anyhow::anyhow!("--tls-cert {}: {e}", self.cert.display()))?;
        let certs = CertificateDer::pem_slice_iter(&cert_pem)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow::anyhow!("--tls-cert {}: {e}", self.cert.display()))?;
        if certs.is_empty() {
            anyhow::bail!(
                "--tls-cert {}: no PEM certificate in the file",
                self.cert.display()
            );
        }
        let key_pem = std::fs::read(&self.key)
            .map_err(|e| anyhow::anyhow!("--tls-key {}: {e}", self.key.display()))?;
        let key = PrivateKeyDer::from_pem_slice(&key_pem).map_err(|e| {
            anyhow::anyhow!("--tls-key {}: no PEM private key: {e}", self.key.display())
        })?;
        // The ring provider, named rather than the process default, so that no feature
        // elsewhere in the build can switch it; rustls 0.23.48 marks it deprecated only
        // because it lacks post-quantum key exchange (aws-lc-rs, which this build leaves
        // out).
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let mut config = rustls::ServerConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()?
            .with_no_client_auth()
            .with_single_cert(certs, key)
            .map_err(|e| {
                anyhow::anyhow!(
                    "--tls-cert {} with --tls-key {}: {e}",
                    self.cert.display(),
                    self.key.display()
                )
            })?;
        config.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(TlsAcceptor::from(Arc::new(config)))
    }
}

/// The server's listening side: its limits, the connections open on all its ports, and
/// the signal that stops them.
pub struct Listen {
    shared: Arc<Shared>,
    /// `true` once stopping; every accept loop and HTTP connection holds a receiver, so
    /// the channel closes when the last of them is done.
    stop: watch::Sender<bool>,
}

/// What every accept loop and connection task reads.
struct Shared {
    header_read_timeout: Duration,
    tls: Option<TlsAcceptor>,
    http: auto::Builder<TokioExecutor>,
    open: Arc<Open>,
    metrics: Arc<Metrics>,
}

impl Listen {
    /// The listening side of `settings` (the TLS files read and checked now).
    pub fn new(settings: Settings, metrics: Arc<Metrics>) -> anyhow::Result<Listen> {
        let tls = settings.tls.as_ref().map(TlsFiles::acceptor).transpose()?;
        let mut http = auto::Builder::new(TokioExecutor::new());
        http.http1()
            .timer(TokioTimer::new())
            .header_read_timeout(settings.header_read_timeout);
        let open = Arc::new(Open {
            max_total: settings.max_connections,
            max_per_ip: settings.max_connections_per_ip,
            counts: Mutex::new(Counts::default()),
            metrics: metrics.clone(),
        });
        Ok(Listen {
            shared: Arc::new(Shared {
                header_read_timeout: settings.header_read_timeout,
                tls,
                http,
                open,
                metrics,
            }),
            stop: watch::Sender::new(false),
        })
    }

    /// `https` with TLS, else `http` (and `wss`/`ws` for WebSockets, by the same test).
    pub fn is_tls(&self) -> bool {
        self.shared.tls.is_some()
    }

    /// Serves `app` on `listener` until [`Listen::stop`]; the task of the accept loop.
    pub fn serve(&self, listener: TcpListener, app: Router) -> JoinHandle<()> {
        let shared = self.shared.clone();
        let stop = self.stop.subscribe();
        tokio::spawn(accept_loop(listener, app, shared, stop))
    }

    /// Connections open now on all ports (WebSockets included).
    pub fn open_connections(&self) -> usize {
        self.shared.open.lock().total
    }

    /// Stops: the accept loops end (their listeners close, so new connections are
    /// refused) and each HTTP connection finishes the request it serves, then closes.
    /// Waits at most `wait` for them; whether they all closed in time.
    pub async fn stop(&self, wait: Duration) -> bool {
        self.signal_stop();
        tokio::time::timeout(wait, self.stop.closed()).await.is_ok()
    }

    /// Tells the accept loops and HTTP connections to stop, without waiting.
    pub fn signal_stop(&self) {
        self.stop.send_replace(true);
    }
}

/// Accepts connections until told to stop, admitting each under the caps.
async fn accept_loop(
    listener: TcpListener,
    app: Router,
    shared: Arc<Shared>,
    mut stop: watch::Receiver<bool>,
) {
    loop {
        let accepted = tokio::select! {
            biased;
            _ = stop.wait_for(|s| *s) => return,
            accepted = listener.accept() => accepted,
        };
        let (tcp, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of file descriptors, mostly: the backlog waits while connections
                // close; retrying at once would spin.
                tracing::warn!("accept: {e}");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let guard = match shared.open.admit(peer.ip()) {
            Ok(g) => g,
            Err(quota) => {
                refuse(tcp, quota, shared.tls.is_some());
                continue;
            }
        };
        // TCP_NODELAY: small WebSocket frames (one per step) must not wait for ACKs (Nagle).
        let _ = tcp.set_nodelay(true);
        tokio::spawn(connection(
            tcp,
            peer,
            guard,
            app.clone(),
            shared.clone(),
            stop.clone(),
        ));
    }
}

/// One admitted connection: its TLS handshake (in the header timeout), then HTTP.
async fn connection(
    tcp: TcpStream,
    peer: SocketAddr,
    guard: Guard,
    app: Router,
    shared: Arc<Shared>,
    stop: watch::Receiver<bool>,
) {
    let Some(acceptor) = &shared.tls else {
        let io = Counted {
            io: tcp,
            _guard: guard,
        };
        return serve_http(io, peer, app, &shared, stop).await;
    };
    match tokio::time::timeout(shared.header_read_timeout, acceptor.accept(tcp)).await {
        Ok(Ok(tls)) => {
            let io = Counted {
                io: tls,
                _guard: guard,
            };
            serve_http(io, peer, app, &shared, stop).await;
        }
        Ok(Err(e)) => tracing::debug!(%peer, "TLS handshake failed: {e}"),
        Err(_) => shared.metrics.inc(
            "connections_timed_out_total",
            label("phase", "tls_handshake"),
        ),
    }
}

/// Serves HTTP/1.1 on `io` (upgrades allowed) until the client is done, the header timeout
/// passes or the server stops; every request carries `ConnectInfo(peer)`.
async fn serve_http<S>(
    io: S,
    peer: SocketAddr,
    app: Router,
    shared: &Shared,
    mut stop: watch::Receiver<bool>,
) where
    S: AsyncRead + AsyncWrite + Unpin + Send + 'static,
{
    let app = app.map_request(move |mut req: axum::http::Request<Incoming>| {
        req.extensions_mut().insert(ConnectInfo(peer));
        req
    });
    let conn = shared
        .http
        .serve_connection_with_upgrades(TokioIo::new(io), TowerToHyperService::new(app));
    tokio::pin!(conn);
    let mut stopping = false;
    let served = loop {
        tokio::select! {
            served = conn.as_mut() => break served,
            _ = stop.wait_for(|s| *s), if !stopping => {
                stopping = true;
                conn.as_mut().graceful_shutdown();
            }
        }
    };
    if let Err(e) = served {
        let timed_out = e
            .downcast_ref::<hyper::Error>()
            .is_some_and(hyper::Error::is_timeout);
        if timed_out {
            shared
                .metrics
                .inc("connections_timed_out_total", label("phase", "header"));
        } else {
            tracing::debug!(%peer, "connection: {e}");
        }
    }
}

/// Which cap refused a connection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Quota {
    Total,
    PerIp,
}

impl Quota {
    fn name(self) -> &'static str {
        match self {
            Quota::Total => "connections",
            Quota::PerIp => "connections_per_ip",
        }
    }
}

/// Answers a connection over a cap and drops it: one non-blocking write of a fixed
/// response (which fits any socket's send buffer), nothing read, nothing awaited. A TLS
/// port cannot answer without a handshake, so it only closes.
fn refuse(tcp: TcpStream, quota: Quota, tls: bool) {
    if !tls {
        let (status, error) = match quota {
            Quota::Total => (
                "503 Service Unavailable",
                "the server has too many connections open; try again in a moment",
            ),
            Quota::PerIp => (
                "429 Too Many Requests",
                "too many connections open from your address; close some first",
            ),
        };
        let body = serde_json::json!({"error": error, "quota": quota.name()}).to_string();
        let response = format!(
            "HTTP/1.1 {status}\r\ncontent-type: application/json\r\nretry-after: 1\r\n\
             content-length: {}\r\nconnection: close\r\n\r\n{body}",
            body.len()
        );
        let _ = tcp.try_write(response.as_bytes());
    }
    drop(tcp);
}

/// The open connections and their caps.
struct Open {
    max_total: usize,
    max_per_ip: usize,
    counts: Mutex<Counts>,
    metrics: Arc<Metrics>,
}

/// Connections open now: in all, and per [`ip_key`] (only keys with some).
#[derive(Default)]
struct Counts {
    total: usize,
    per_ip: HashMap<IpAddr, usize>,
}

impl Open {
    fn lock(&self) -> std::sync::MutexGuard<'_, Counts> {
        self.counts.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A place for a connection from `ip`, or the cap it is over.
    fn admit(self: &Arc<Self>, ip: IpAddr) -> Result<Guard, Quota> {
        let key = crate::access::counted_address(ip);
        let quota = {
            let mut c = self.lock();
            let from_ip = c.per_ip.get(&key).copied().unwrap_or(0);
            if c.total >= self.max_total {
                Some(Quota::Total)
            } else if from_ip >= self.max_per_ip {
                Some(Quota::PerIp)
            } else {
                c.total += 1;
                c.per_ip.insert(key, from_ip + 1);
                None
            }
        };
        if let Some(quota) = quota {
            self.metrics
                .inc("connections_refused_total", label("quota", quota.name()));
            return Err(quota);
        }
        self.metrics.gauge_add("connections_open", String::new(), 1);
        Ok(Guard {
            open: self.clone(),
            key,
        })
    }
}

/// One connection's place under the caps; given back when dropped.
struct Guard {
    open: Arc<Open>,
    key: IpAddr,
}

impl Drop for Guard {
    fn drop(&mut self) {
        {
            let mut c = self.open.lock();
            c.total -= 1;
            if let Some(n) = c.per_ip.get_mut(&self.key) {
                *n -= 1;
                if *n == 0 {
                    c.per_ip.remove(&self.key);
                }
            }
        }
        self.open
            .metrics
            .gauge_add("connections_open", String::new(), -1);
    }
}

/// A connection's I/O with its [`Guard`]: wherever hyper moves the I/O (into an upgraded
/// WebSocket too), the place goes with it and is freed when the socket is dropped.
struct Counted<S> {
    io: S,
    _guard: Guard,
}

impl<S: AsyncRead + Unpin> AsyncRead for Counted<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Counted<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_freed_when_guards_drop() {
        let open = Arc::new(Open {
            max_total: 3,
            max_per_ip: 2,
            counts: Mutex::new(Counts::default()),
            metrics: Arc::new(Metrics::default()),
        });
        let one: IpAddr = "10.0.0.1".parse().unwrap();
        let two: IpAddr = "10.0.0.2".parse().unwrap();
        let a = open.admit(one).unwrap();
        let b = open.admit(one).unwrap();
        assert_eq!(open.admit(one).err(), Some(Quota::PerIp));
        let c = open.admit(two).unwrap();
        assert_eq!(open.admit(two).err(), Some(Quota::Total));
        drop(a);
        let d = open.admit(one).unwrap();
        drop((b, c, d));
        let counts = open.lock();
        assert_eq!(counts.total, 0);
        assert!(counts.per_ip.is_empty());
    }

    #[test]
    fn tls_flags_go_together() {
        let p = Path::new("x.pem");
        assert!(TlsFiles::from_flags(None, None).unwrap().is_none());
        assert!(TlsFiles::from_flags(Some(p), Some(p)).unwrap().is_some());
        let e = TlsFiles::from_flags(Some(p), None).unwrap_err().to_string();
        assert!(e.contains("--tls-key"), "{e}");
        let e = TlsFiles::from_flags(None, Some(p)).unwrap_err().to_string();
        assert!(e.contains("--tls-cert"), "{e}");
    }
}
