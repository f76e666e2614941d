//! Batches for a model, made on the loader's own threads: the one loader `coldforge train` runs and the
//! Python `PairLoader` drives.
//!
//! - [`images`]: where images come from, by key (a shard folder, a panorama manifest, a manifest with a
//!   plan made on the fly).
//! - [`input`]: an image as the network's input (area-averaged, CHW, floats or bytes).
//! - [`batch`]: what a batch holds, and the batches of an epoch's pairs (or a classifier's images),
//!   each distinct image of a batch decoded once; one rank's part of an epoch.
//! - [`ring`]: worker threads making batches ahead, handed out in order in reused buffers.

pub mod batch;
pub mod images;
pub mod input;
pub mod ring;

pub use batch::{
    Batch, DecodedCache, Dtype, ImageBatches, InputSpec, PairBatches, Part, Pixels, epoch_pairs,
    image_order,
};
pub use images::Images;
pub use input::{to_input, to_input_into, to_input_u8_into};
pub use ring::{Batches, Lent, Next, Ring};
