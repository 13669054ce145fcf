//! Tools around the balance-rig daemon. Each binary in `src/bin` is one
//! tool; the modules here are what they share.

pub mod report;
pub mod trace;
