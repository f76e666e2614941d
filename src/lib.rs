//! coldforge: a toolkit for omnidirectional robot-image datasets.
//!
//! It reproduces, and goes beyond, the data pipeline of Cabrera et al., "An experimental evaluation of
//! Siamese Neural Networks for robot localization using omnidirectional imaging in indoor environments":
//! COLD-Freiburg ingest, mirror calibration and unwrapping, the paper's augmentations, sharded training sets,
//! pair sampling, a Siamese trainer and global localization. Each stage is one module; `docs/architecture.md`
//! draws the picture.
#![deny(missing_docs)]

pub mod augment;
pub mod bench;
pub mod chart;
pub mod cold;
pub mod dataset;
pub mod demo;
pub mod draw;
pub mod error;
pub mod evaluate;
pub mod experiment;
pub mod files;
pub mod formats;
pub mod geom;
pub mod image_io;
pub mod ingest;
pub mod jpeg;
pub mod loader;
pub mod localize;
pub mod manifest;
pub mod omni;
pub mod pairs;
pub mod pipeline;
pub mod plan;
pub mod progress;
pub mod report;
pub mod seed;
pub mod sets;
pub mod shard;
pub mod simd;
pub mod stages;
pub mod synth;
pub mod timing;
pub mod train;

pub use error::{Error, Result};
