//! One kept-alive HTTP/1.1 connection to one HTTP seat's agent server, at the addresses
//! checked when the seat was taken (never resolved again, so a name cannot be rebound to
//! another address mid-match; redirects are answers like any other, never followed).
//! A request that fails or runs past its deadline drops the connection (a late answer
//! would be read as the next one's); the next request connects again.

use crate::metrics::Metrics;
use axum::body::{Body, Bytes};
use axum::http::{header, Method, Request, StatusCode};
use hyper::client::conn::http1::{self, SendRequest};
use hyper_util::rt::TokioIo;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpStream;
use tokio::task::JoinHandle;
use tokio::time::Instant;

/// Largest answer read from an agent server: the reference's answers are a few bytes
/// (`{"action": 3}`); a bigger one fails the request.
pub const MAX_ANSWER_BYTES: usize = 64 * 1024;

/// What the server calls itself to agent servers.
const USER_AGENT: &str = concat!("pommer-server/", env!("CARGO_PKG_VERSION"));

/// Why a request got no answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CallError {
    /// No connection could be made (refused, unreachable).
    Connect(String),
    /// The deadline passed first.
    Timeout,
    /// The connection broke, or the answer was over [`MAX_ANSWER_BYTES`].
    Failed(String),
}

impl std::fmt::Display for CallError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CallError::Connect(e) => write!(f, "cannot connect: {e}"),
            CallError::Timeout => write!(f, "no answer before the deadline"),
            CallError::Failed(e) => write!(f, "{e}"),
        }
    }
}

/// A live connection: the request sender and the task that drives it (ended with it).
struct Live {
    sender: SendRequest<Body>,
    driver: JoinHandle<()>,
}

impl Drop for Live {
    fn drop(&mut self) {
        self.driver.abort();
    }
}

/// One seat's connection to its agent server.
pub struct Conn {
    addrs: Vec<SocketAddr>,
    /// The `Host` header: the URL's host and port.
    host: String,
    live: Option<Live>,
    /// Counts the connections made (`http_seat_connections_total`: one per seat for a
    /// whole match when the agent server keeps it alive).
    metrics: Arc<Metrics>,
}

impl Conn {
    /// A connection to be made to the first of `addrs` that answers, naming `host`.
    pub fn new(addrs: Vec<SocketAddr>, host: String, metrics: Arc<Metrics>) -> Conn {
        Conn {
            addrs,
            host,
            live: None,
            metrics,
        }
    }

    /// Sends `method path` (with a JSON `body`, if any) and reads the answer, all before
    /// `deadline`: its status and body.
    pub async fn call(
        &mut self,
        method: Method,
        path: &str,
        body: Option<Bytes>,
        deadline: Instant,
    ) -> Result<(StatusCode, Bytes), CallError> {
        let r = tokio::time::timeout_at(deadline, self.exchange(method, path, body)).await;
        let r = r.unwrap_or(Err(CallError::Timeout));
        if r.is_err() {
            self.live = None;
        }
        r
    }

    async fn exchange(
        &mut self,
        method: Method,
        path: &str,
        body: Option<Bytes>,
    ) -> Result<(StatusCode, Bytes), CallError> {
        let reused = self.live.is_some();
        match self.send(&method, path, body.clone()).await {
            // A kept-alive connection the server closed meanwhile: once more on a new one
            // (the request never left, so it is not sent twice).
            Err(SendError::Canceled(_)) if reused => {
                self.live = None;
                self.send(&method, path, body)
                    .await
                    .map_err(SendError::into_call)
            }
            r => r.map_err(SendError::into_call),
        }
    }

    async fn send(
        &mut self,
        method: &Method,
        path: &str,
        body: Option<Bytes>,
    ) -> Result<(StatusCode, Bytes), SendError> {
        let mut req = Request::builder()
            .method(method.clone())
            .uri(path)
            .header(header::HOST, &self.host)
            .header(header::USER_AGENT, USER_AGENT)
            .header(header::ACCEPT, "*/*");
        if body.is_some() {
            req = req.header(header::CONTENT_TYPE, "application/json");
        }
        let req = req
            .body(body.map_or_else(Body::empty, Body::from))
            .map_err(|e| SendError::Other(CallError::Failed(format!("bad request: {e}"))))?;
        let live = self.connected().await.map_err(SendError::Other)?;
        let resp = match live.sender.send_request(req).await {
            Ok(r) => r,
            Err(e) if e.is_canceled() => return Err(SendError::Canceled(e.to_string())),
            Err(e) => return Err(SendError::Other(CallError::Failed(e.to_string()))),
        };
        let status = resp.status();
        let bytes = axum::body::to_bytes(Body::new(resp.into_body()), MAX_ANSWER_BYTES)
            .await
            .map_err(|e| {
                SendError::Other(CallError::Failed(format!(
                    "the answer broke off or is over {MAX_ANSWER_BYTES} bytes: {e}"
                )))
            })?;
        Ok((status, bytes))
    }

    /// The live connection, made if there is none or the server closed it.
    async fn connected(&mut self) -> Result<&mut Live, CallError> {
        if let Some(live) = &mut self.live {
            if live.sender.ready().await.is_err() {
                self.live = None;
            }
        }
        if self.live.is_none() {
            self.live = Some(self.connect().await?);
            self.metrics
                .inc("http_seat_connections_total", String::new());
        }
        Ok(self.live.as_mut().expect("connected above"))
    }

    async fn connect(&self) -> Result<Live, CallError> {
        let mut last = String::from("no address");
        for addr in &self.addrs {
            match TcpStream::connect(addr).await {
                Ok(stream) => {
                    // Small requests answered at once: no Nagle delay (as for WebSockets).
                    let _ = stream.set_nodelay(true);
                    let (sender, conn) = http1::handshake(TokioIo::new(stream))
                        .await
                        .map_err(|e| CallError::Connect(format!("{addr}: {e}")))?;
                    let driver = tokio::spawn(async move {
                        let _ = conn.await;
                    });
                    return Ok(Live { sender, driver });
                }
                Err(e) => last = format!("{addr}: {e}"),
            }
        }
        Err(CallError::Connect(last))
    }
}

/// A send's failure: `Canceled` when the request never left (the connection was closed).
enum SendError {
    Canceled(String),
    Other(CallError),
}

impl SendError {
    fn into_call(self) -> CallError {
        match self {
            SendError::Canceled(e) => CallError::Failed(e),
            SendError::Other(e) => e,
        }
    }
}
