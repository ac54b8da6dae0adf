//! Scans: the state machine and run loop ([`engine`]), their files on disk
//! ([`store`]) and their export ([`export`]).

pub mod engine;
pub mod export;
pub mod recover;
pub mod store;

pub use engine::Engine;
