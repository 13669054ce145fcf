//! Tools around the balance-rig daemon. Each binary in `src/bin` is one
//! tool; the modules here are what they share.

pub mod annotate;
pub mod bridge;
pub mod cli;
pub mod csv;
pub mod monitor;
pub mod plot;
pub mod report;
pub mod resim;
pub mod whole;
