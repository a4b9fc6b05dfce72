//! Shading: the BRDF and the 8-wide pixel shader.

pub mod brdf;
pub mod lights;
