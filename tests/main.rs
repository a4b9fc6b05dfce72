//! The one integration-test binary. Each module tests one stage or one promise.

mod agreement;
mod api;
mod batch;
mod bench;
mod brdf;
mod cli;
mod cold;
mod common;
mod compare;
mod env;
mod gathers;
mod gltf;
mod gltf_gen;
#[cfg(feature = "gpu")]
mod gpu;
mod ibl_fis;
mod ibl_mc;
mod layers;
mod msaa;
mod pathtrace;
mod raster;
mod render;
mod shadows;
mod skips;
mod stress;
mod textures;
#[cfg(feature = "window")]
mod view;
