//! The abuse suite: the server against hostile clients, one test per attack of
//! `docs/security.md` (bounded loops on loopback, each test stopping by itself). One test
//! binary with a module per part, so that CI links it once.

mod connections;
mod faults;
mod identity;
mod ws;
