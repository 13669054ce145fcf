//! Empty: it exists so that `[build-dependencies]` are resolved, and with
//! them the host's features of the crates listed there.

fn main() {}
