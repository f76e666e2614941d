//! No code: this crate only asks for dependency features (see its Cargo.toml), so that every build of
//! coldforge compiles its dependencies once.
#![no_std]
