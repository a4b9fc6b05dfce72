//! The one integration-test binary. Each module tests one stage or one promise.

mod agreement;
mod api;
mod batch;
mod bench;
mod blend;
mod brdf;
mod cli;
mod cold;
mod common;
mod compare;
mod env;
mod ext_textures;
mod front;
mod gathers;
mod gltf;
mod gltf_gen;
#[cfg(feature = "gpu")]
mod gpu;
mod ibl_fis;
mod ibl_mc;
mod layers;
mod materials;
mod msaa;
mod occlusion;
mod pathtrace;
mod png_encoder;
mod raster;
mod render;
mod shadows;
mod sheen;
mod skips;
mod stress;
mod texture_formats;
mod textures;
mod transmission;
#[cfg(feature = "window")]
mod view;
