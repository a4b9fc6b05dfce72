//! Built-in scenes: TOML files under `assets/scenes/`, compiled into the binary (see
//! [`crate::internals::assets`]) so that `specula render spheres` works anywhere. Users copy and edit
//! the same files.

use std::path::PathBuf;

/// A built-in scene: its name and one line on what it shows.
pub struct Builtin {
    pub name: &'static str,
    pub about: &'static str,
}

impl Builtin {
    /// The scene's TOML file (served from the binary when not on disk).
    pub fn path(&self) -> PathBuf {
        crate::assets::root()
            .join("scenes")
            .join(format!("{}.toml", self.name))
    }
}

pub const ALL: &[Builtin] = &[
    Builtin {
        name: "spheres",
        about: "7x7 UV spheres (64x32 segments, ~194k triangles): metallic down the rows, roughness across; IBL + 3 lights",
    },
    Builtin {
        name: "suzanne",
        about: "Suzanne (14.8k triangles) in gold, on a plane; IBL + key and rim lights",
    },
    Builtin {
        name: "bunny",
        about: "Stanford bunny (5.6k triangles), rough dielectric; sun environment + spot light",
    },
    Builtin {
        name: "lights",
        about: "punctual lights only (directional, point, spot), no environment: the closed-form case",
    },
    Builtin {
        name: "many_lights",
        about: "1 024 small point lights over a floor with 25 spheres, no environment (tiled light culling)",
    },
    Builtin {
        name: "stress",
        about: "the nasty cases at once (sun HDRI, grazing near-plane floor, roughness 0 and 1, f16-max emitter, 1e30 light, zero-width spot, slivers); must render clean",
    },
    Builtin {
        name: "furnace",
        about: "white Lambert and metal spheres in a uniform white environment (energy test)",
    },
    Builtin {
        name: "textured",
        about: "PBR textures: checker floor (base colour, metallic-roughness) and a brick wall (normal, occlusion, emissive maps); studio IBL + 2 lights",
    },
    Builtin {
        name: "shadows",
        about: "a sphere, Suzanne and a small sphere on a floor: sun + spot + point light, all casting soft shadows, park environment",
    },
    Builtin {
        name: "example",
        about: "the example scene from the format documentation",
    },
];

/// Names of all built-ins.
pub const NAMES: [&str; 10] = [
    "spheres",
    "suzanne",
    "bunny",
    "lights",
    "many_lights",
    "stress",
    "furnace",
    "textured",
    "shadows",
    "example",
];

pub fn find(name: &str) -> Option<&'static Builtin> {
    ALL.iter().find(|b| b.name == name)
}
