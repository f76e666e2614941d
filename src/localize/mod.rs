//! Global localization against the visual map. So far: the nearest-neighbour index over the map's
//! descriptors (`knn`).

pub mod knn;
