//! No code: this crate only depends, with the workspace's features, on the
//! dependencies its members share (see its Cargo.toml), so that every
//! member's build resolves them as the workspace's build does and a build
//! of one crate is reused by the build of all.
