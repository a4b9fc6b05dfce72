//! The one integration-test binary. Each module tests one stage or one promise.

mod brdf;
mod cli;
mod common;
mod compare;
mod env;
#[cfg(feature = "gpu")]
mod gpu;
mod pathtrace;
mod raster;
mod render;
mod stress;
