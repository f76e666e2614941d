//! The COLD database's naming conventions: sequence folders, frame file names and room labels
//! (docs/cold.md). Shared by `synth`, which writes them, and `ingest`, which reads them.

pub mod name;
pub mod sequence;

pub use name::FrameName;
pub use sequence::{Condition, SequenceId};

/// The nine room labels of COLD-Freiburg part A, with the letter O (the paper prints a zero by mistake).
pub const FREIBURG_A_ROOMS: [&str; 9] = [
    "1PO-A", "2PO1-A", "2PO2-A", "CR-A", "KT-A", "LO-A", "PA-A", "ST-A", "TL-A",
];
