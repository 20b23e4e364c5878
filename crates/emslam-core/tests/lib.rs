//! Integration tests of emslam-core, mirroring `src/`.
#![allow(missing_docs)]

mod grid_sharing;
mod information;
mod tile_cache;
