//! A real nginx in front of servers, as `docs/deploy.md` configures it for replicas: one
//! upstream that routes each request by its `X-Pommer-Session` header (consistent hash; a
//! request without one goes to any replica), WebSocket upgrades passed through. Started in
//! the foreground, on a free loopback port, from the `nginx` binary (`.ci/run` installs
//! the distribution's package); killed when dropped.

use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The nginx configuration of `docs/deploy.md` for `replicas`, listening on `listen`,
/// with its files under `prefix`.
pub fn config(listen: SocketAddr, replicas: &[SocketAddr], prefix: &Path) -> String {
    let servers: String = replicas
        .iter()
        .map(|r| format!("        server {r};\n"))
        .collect();
    let p = prefix.display();
    format!(
        "daemon off;
master_process off;
pid {p}/nginx.pid;
error_log {p}/error.log warn;
events {{ worker_connections 4096; }}
http {{
    access_log off;
    client_body_temp_path {p}/body;
    proxy_temp_path {p}/proxy;
    fastcgi_temp_path {p}/fastcgi;
    uwsgi_temp_path {p}/uwsgi;
    scgi_temp_path {p}/scgi;
    # A session's requests go to one replica; requests without a session anywhere.
    map $http_x_pommer_session $pommer_route {{
        ''      $request_id;
        default $http_x_pommer_session;
    }}
    # Keep-alive to the replicas, except for WebSocket upgrades.
    map $http_upgrade $pommer_connection {{
        ''      '';
        default upgrade;
    }}
    upstream pommer {{
        hash $pommer_route consistent;
{servers}        keepalive 64;
    }}
    server {{
        listen {listen};
        client_max_body_size 64m;
        location / {{
            proxy_pass http://pommer;
            proxy_http_version 1.1;
            proxy_set_header Upgrade $http_upgrade;
            proxy_set_header Connection $pommer_connection;
            proxy_set_header Host $host;
            proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
            proxy_read_timeout 1h;
            proxy_send_timeout 1h;
        }}
    }}
}}
"
    )
}

/// A running nginx; killed when dropped.
pub struct Nginx {
    child: Child,
    /// Where it listens.
    pub addr: SocketAddr,
    _dir: tempfile::TempDir,
}

impl Nginx {
    /// Starts nginx in front of `replicas`; panics (the test fails) if it cannot.
    pub fn start(replicas: &[SocketAddr]) -> Nginx {
        let dir = tempfile::tempdir().expect("temp dir");
        let addr = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port");
        let conf = dir.path().join("nginx.conf");
        std::fs::write(&conf, config(addr, replicas, dir.path())).expect("nginx.conf");
        let bin = ["nginx", "/usr/sbin/nginx"]
            .into_iter()
            .find(|b| Command::new(b).arg("-v").output().is_ok())
            .expect("nginx is not installed: .ci/run installs it (apt-get install nginx)");
        let mut child = Command::new(bin)
            .arg("-p")
            .arg(dir.path())
            .arg("-c")
            .arg(&conf)
            .arg("-e")
            .arg(dir.path().join("error.log"))
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("nginx starts");
        let until = Instant::now() + Duration::from_secs(10);
        while std::net::TcpStream::connect(addr).is_err() {
            if let Some(status) = child.try_wait().expect("try_wait") {
                let log = std::fs::read_to_string(dir.path().join("error.log")).unwrap_or_default();
                panic!("nginx exited ({status}): {log}");
            }
            assert!(Instant::now() < until, "nginx did not listen in 10 s");
            std::thread::sleep(Duration::from_millis(20));
        }
        Nginx {
            child,
            addr,
            _dir: dir,
        }
    }
}

impl Drop for Nginx {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
