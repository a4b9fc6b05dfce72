//! The one integration-test binary. Each module tests one stage or one promise.

mod brdf;
mod cli;
mod common;
mod compare;
mod env;
mod pathtrace;
mod raster;
mod render;
mod stress;
#[cfg(feature = "window")]
mod view;
