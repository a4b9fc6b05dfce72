//! Specula: a GPU-free physically based renderer.
//!
//! ```text
//! scene file (TOML), glTF, OBJ ──► Scene { camera, meshes, materials, lights, environment } scene/
//!     │ prepare once, cache: env map ─► cubemap ─► prefiltered mips, SH9, DFG LUT   env/prepare.rs
//!     ▼
//! vertex transform ─► clip (near plane, guard band) + cull ─► setup (fixed point)   raster/
//!     ─► bin triangles into 64×64 tiles ─► per tile, in parallel (rayon):           render.rs
//!           rasterize 8-pixel blocks (coverage mask, depth) ─► visibility buffer    raster/visibility.rs
//!           ─► shade visible pixels 8 at a time (PBR: lights + IBL)                 shade/tile.rs
//!     ─► frame (tile-major radiance + ids) ─► resolve (exposure, tone map, sRGB)    frame.rs, resolve.rs
//!     ─► PNG / EXR                                                                  output.rs
//!     └─► live window (feature `window`)                                            view/
//! shared physics below every renderer (BRDF, lights, samplers)                      brdf/
//! references: one-bounce path tracer, wgpu on Vulkan (feature `gpu`)                pathtrace/, gpu/
//! ```
//!
//! Every stage is a module named after it (`src/<stage>`); `render.rs` runs them in order
//! and reports the time of each. The stages are private to the crate; [`internals`] shows
//! them to the project's own CLI, benches and tests.
//!
//! # Using the library
//!
//! The crate root is the API (every type it names is re-exported here):
//!
//! - [`load`] a scene: a built-in name, a TOML scene file, or a glTF (`.gltf`, `.glb`) or
//!   OBJ model; adjust the [`Scene`] (size, exposure, camera, …) as you like;
//! - [`Prepared::new`] (or [`Prepared::with_settings`], [`IblSettings`]) prepares its image
//!   light once — from the disk cache when it can;
//! - [`Prepared::render`] (or [`Prepared::render_size`]) renders a frame with
//!   [`RenderOptions`] on all cores, giving an [`Image`]: linear pixels
//!   ([`Image::pixel`], [`Image::linear`]), 8-bit sRGB ([`Image::to_srgb8`]), or a PNG or
//!   EXR file ([`Image::write`]);
//! - [`compare()`] measures how far an image is from a reference ([`Metrics`]).
//!
//! The pixels and files are those of `specula render` for the same scene and options.
//! Failures are an [`Error`] whose message is one line.
//!
//! ```
//! let mut scene = specula::load("spheres")?; // or "model.glb", "scene.toml", …
//! scene.image.width = 64;
//! scene.image.height = 36;
//! let prepared = specula::Prepared::new(scene)?;
//! let image = prepared.render(&specula::RenderOptions::default())?;
//!
//! let centre = image.pixel(32, 18); // linear RGB radiance
//! assert!(centre.is_finite() && centre.max_element() > 0.0);
//!
//! // A PNG: the scene's exposure and tone map, then sRGB (EXR: the linear pixels).
//! let path = std::env::temp_dir().join("specula-doc-spheres.png");
//! image.write(&path)?;
//! # std::fs::remove_file(&path).ok();
//! # Ok::<(), specula::Error>(())
//! ```
//!
//! `examples/render_gltf.rs` renders a glTF model to a PNG with these calls:
//! `cargo run --release --example render_gltf -- model.glb out.png`.

#![deny(unsafe_code)]

mod api;
mod assets;
mod batch;
mod bench;
mod brdf;
mod compare;
mod env;
mod error;
mod frame;
#[cfg(feature = "gpu")]
mod gpu;
// The process allocator's huge-page advice (`madvise`, one `unsafe` with its `// SAFETY:`).
#[allow(unsafe_code)]
mod hugepages;
mod matte;
mod output;
mod pathtrace;
mod raster;
mod render;
mod resolve;
mod scene;
mod shade;
mod shadow;
mod tonemap;
// The one module allowed `unsafe` (unchecked gather loads, each with a `// SAFETY:` line).
#[allow(unsafe_code)]
mod simd;
mod texture;
#[cfg(feature = "window")]
mod view;

/// The pipeline's stages themselves, for the project's own CLI, benches, tests and fuzz
/// targets: every stage module as it is inside the crate (`internals::raster::bin`, …).
/// Not a stable interface — embed through the crate-root API above, which keeps its
/// signatures while these change with the renderer.
pub mod internals {
    pub mod assets {
        //! See the crate-internal module of the same name.
        pub use crate::assets::*;
    }
    pub mod batch {
        //! See the crate-internal module of the same name.
        pub use crate::batch::*;
    }
    pub mod bench {
        //! See the crate-internal module of the same name.
        pub use crate::bench::*;
    }
    pub mod brdf {
        //! See the crate-internal module of the same name.
        pub use crate::brdf::*;
    }
    pub mod compare {
        //! See the crate-internal module of the same name.
        pub use crate::compare::*;
    }
    pub mod env {
        //! See the crate-internal module of the same name.
        pub use crate::env::*;
    }
    pub mod error {
        //! See the crate-internal module of the same name.
        pub use crate::error::*;
    }
    pub mod frame {
        //! See the crate-internal module of the same name.
        pub use crate::frame::*;
    }
    #[cfg(feature = "gpu")]
    pub mod gpu {
        //! See the crate-internal module of the same name.
        pub use crate::gpu::*;
    }
    pub mod hugepages {
        //! See the crate-internal module of the same name.
        pub use crate::hugepages::*;
    }
    pub mod output {
        //! See the crate-internal module of the same name.
        pub use crate::output::*;
    }
    pub mod pathtrace {
        //! See the crate-internal module of the same name.
        pub use crate::pathtrace::*;
    }
    pub mod raster {
        //! See the crate-internal module of the same name.
        pub use crate::raster::*;
    }
    pub mod matte {
        //! See the crate-internal module of the same name.
        pub use crate::matte::*;
    }
    pub mod render {
        //! See the crate-internal module of the same name.
        pub use crate::render::*;
    }
    pub mod shadow {
        //! See the crate-internal module of the same name.
        pub use crate::shadow::*;
    }
    pub mod resolve {
        //! See the crate-internal module of the same name.
        pub use crate::resolve::*;
    }
    pub mod scene {
        //! See the crate-internal module of the same name.
        pub use crate::scene::*;
    }
    pub mod shade {
        //! See the crate-internal module of the same name.
        pub use crate::shade::*;
    }
    pub mod simd {
        //! See the crate-internal module of the same name.
        pub use crate::simd::*;
    }
    pub mod texture {
        //! See the crate-internal module of the same name.
        pub use crate::texture::*;
    }
    pub mod tonemap {
        //! See the crate-internal module of the same name.
        pub use crate::tonemap::*;
    }
    #[cfg(feature = "window")]
    pub mod view {
        //! See the crate-internal module of the same name.
        pub use crate::view::*;
    }
}

pub use api::{Image, Prepared, compare, load};
pub use compare::Metrics;
pub use env::{DiffuseMode, IblSettings};
pub use error::{Error, Result};
pub use glam::Vec3;
pub use render::{RenderOptions, Stats};
pub use scene::{Geometry, IblDirection, ImageSettings, Scene, Tonemap};
pub use shade::DebugView;
