//! Global localization against the visual map (the paper's "Global Localization"): describe every map and
//! test image (`describe`: a trained model, or the HOG and gist baselines), find each query's nearest map
//! descriptor (`knn`), take that image's pose as the estimate, and measure the error (`metrics`). `places`
//! reads the sets; `picture` draws the building and the error CDFs; `run` is the whole pipeline of
//! `coldforge localize` and its typed report.

pub mod describe;
pub mod gist;
pub mod hog;
pub mod knn;
pub mod metrics;
pub mod picture;
pub mod places;
pub mod run;
