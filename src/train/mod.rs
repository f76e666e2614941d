//! The Siamese trainer (burn, on the CPU): architectures and head (`model`), the contrastive loss (`loss`),
//! images by key and the batch loader (`data`), the run loop and run folder (`run`), a new or resumed
//! run's config, data and trainer (`setup`), the learning-rate schedule (`schedule`), room-discrimination
//! evaluation (`eval`), one timed step (`timing`), torchvision weights (`pretrained`), and the one place the backend is chosen
//! (`backend`).

pub mod arch;
pub mod backend;
pub mod commit;
pub mod config;
pub mod eval;
pub mod export;
pub mod footprint;
pub mod loss;
pub mod memory;
pub mod model;
pub mod pretrained;
pub mod run;
pub mod rundir;
pub mod schedule;
pub mod setup;
pub mod spec;
pub mod timing;
pub mod trainer;
pub mod weights;
