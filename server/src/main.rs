//! `server`: start the Pommerman server (see `server --help`).

use clap::Parser;
use server::ServerConfig;

#[tokio::main]
async fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let config = ServerConfig::parse();
    match server::app::start(config).await {
        Ok(running) => {
            println!(
                "listening on http://{} (WebSocket ws://{}/)",
                running.addr, running.addr
            );
            for (agent, addr) in &running.agent_addrs {
                println!("agent {agent} on http://{addr}/ (reference HTTP agent protocol)");
            }
            let _ = tokio::signal::ctrl_c().await;
            running.shutdown();
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
    }
}
