//! Specula: a GPU-free physically based renderer.
//!
//! ```text
//! scene file (TOML) ──► Scene { camera, meshes, materials, lights, environment }   scene/
//!     │ prepare once, cache: env map ─► cubemap ─► prefiltered mips, SH9, DFG LUT   env/
//!     ▼
//! vertex transform ─► clip (near plane, guard band) + cull ─► setup (fixed point)   raster/
//!     ─► bin triangles into 64×64 tiles ─► per tile, in parallel (rayon):
//!           rasterize 8-pixel blocks (coverage mask, depth) ─► visibility buffer
//!           ─► shade visible pixels 8 at a time (PBR: lights + IBL)                 shade/
//!     ─► resolve (exposure, tone map, sRGB) ─► PNG / EXR                            resolve.rs, output.rs
//!                                           └─► live window (feature `window`)     view/
//! ```
//!
//! Every stage is a module named after it; [`render::render`] runs them in order and
//! reports the time of each.

#![deny(unsafe_code)]

pub mod assets;
pub mod batch;
pub mod bench;
pub mod brdf;
pub mod compare;
pub mod env;
pub mod error;
pub mod frame;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod output;
pub mod pathtrace;
pub mod raster;
pub mod render;
pub mod resolve;
pub mod scene;
pub mod shade;
// The one module allowed `unsafe` (unchecked gather loads, each with a `// SAFETY:` line).
#[allow(unsafe_code)]
pub mod simd;
pub mod texture;
#[cfg(feature = "window")]
pub mod view;

pub use error::{Error, Result};
