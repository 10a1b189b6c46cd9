//! The integration suite: the real server on real ports, driven as its users drive it (the
//! reference's clients' protocols, the HTTP API, the ladder, replicas on PostgreSQL behind
//! nginx, the trainer pushing checkpoints). One test binary with a module per part, so
//! that CI compiles and links the server into it once, not once per part; run one part
//! with `cargo test --release --workspace --test suite -- PART::`.

mod admin_swap;
mod agent_protocol;
mod decision_parity;
mod http_act;
mod http_edges;
mod http_seats;
mod ladder;
mod matches_api;
mod openapi;
mod planners;
mod radio;
mod replicas;
mod replicas_nginx;
mod shipped_policy;
mod trainer_run;
mod ws_protocol;
