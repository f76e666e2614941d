//! Empty: present so that the `[build-dependencies]` entry (syn's features for the host) is part of the
//! build graph.
fn main() {}
