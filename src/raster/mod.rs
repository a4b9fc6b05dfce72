//! The rasterizer's stages, in data-flow order: [`transform`] → [`clip`] → [`setup`] →
//! [`bin`] (the parallel front end) → [`tile`] (coverage and depth per tile).

pub mod bin;
pub mod clip;
pub mod setup;
pub mod tile;
pub mod transform;
