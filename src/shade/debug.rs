//! The debug views: false-colour images of what the shader reads (normals, material
//! inputs, depth) and of what the rasterizer did (overdraw, the tile grid).
//!
//! Takes: nothing but a name (the CLI's `--debug`, through [`clap::ValueEnum`]). Produces: the [`DebugView`] the tile
//! shader switches on, and the colour scale of the overdraw view.

use glam::Vec3;

/// What the shader writes: the lit image, or one of the debug views (false colours in
/// [0, 1], to be resolved without exposure or tone mapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DebugView {
    #[default]
    Off,
    /// World normal × ½ + ½.
    Normals,
    BaseColor,
    Roughness,
    Metallic,
    /// 1 / (1 + distance / 4): near is bright.
    Depth,
    /// Fragments rasterized per pixel (before the depth test): 0 black, 1 blue, 2 green,
    /// 3 yellow, 4 and more red.
    Overdraw,
    /// The lit image with the 64×64 tile grid drawn over it; tiles no triangle touches
    /// are tinted.
    Tiles,
}

impl DebugView {
    pub const ALL: [DebugView; 8] = [
        DebugView::Off,
        DebugView::Normals,
        DebugView::BaseColor,
        DebugView::Roughness,
        DebugView::Metallic,
        DebugView::Depth,
        DebugView::Overdraw,
        DebugView::Tiles,
    ];
    pub fn name(self) -> &'static str {
        match self {
            DebugView::Off => "off",
            DebugView::Normals => "normals",
            DebugView::BaseColor => "base-color",
            DebugView::Roughness => "roughness",
            DebugView::Metallic => "metallic",
            DebugView::Depth => "depth",
            DebugView::Overdraw => "overdraw",
            DebugView::Tiles => "tiles",
        }
    }
    /// True for the false-colour views (resolved without exposure and tone mapping).
    pub fn is_false_colour(self) -> bool {
        !matches!(self, DebugView::Off | DebugView::Tiles)
    }
    /// Colour of an overdraw count.
    pub fn overdraw_colour(count: u32) -> Vec3 {
        match count {
            0 => Vec3::ZERO,
            1 => Vec3::new(0.1, 0.2, 1.0),
            2 => Vec3::new(0.1, 0.9, 0.2),
            3 => Vec3::new(1.0, 0.9, 0.1),
            _ => Vec3::new(1.0, 0.1, 0.1),
        }
    }
}

/// `--debug` takes the names of [`DebugView::name`]. Written out rather than derived: the
/// derive would show the variants' doc comments in `--help`, and spell the names a second
/// time.
impl clap::ValueEnum for DebugView {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}
