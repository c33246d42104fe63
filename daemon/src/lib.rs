//! osifd, the osif daemon (being written): `config` (typed TOML), `rt` (the real-time thread),
//! `svc` (iceoryx2 services), `supervisor` (robot state machine, lease).

pub mod config;
