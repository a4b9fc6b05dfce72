//! The one-bounce estimator: radiance along one camera ray.
//!
//! Takes: a [`Prepared`] scene (world triangles in a [`Bvh`], per-vertex world normals,
//! material constants, lights, the environment and its sampling distribution) and a ray.
//! Produces: one unbiased sample of
//!
//! ```text
//! L(x → eye) = Le(x) + Σ_lights f(l_i, v) (n·l_i) E_i V(x, l_i)
//!            + ∫ f(l, v) (n·l) L_env(l) V(x, l) dl          (one bounce, no recursion)
//! ```
//!
//! at the first surface x the ray hits, or the background where it misses. Punctual lights
//! are deltas: evaluated exactly, with a shadow ray when visibility is on. A light with a
//! size (`radius` of a point or spot light, `angular_diameter` of the sun) keeps that
//! closed-form shading, and its visibility V becomes the fraction of its emitter's cone
//! that is unoccluded: the shadow ray aims at a direction drawn uniformly in the cone the
//! sphere (or the sun's disk) subtends ([`sample_emitter`]), which is what the
//! rasterizer's PCSS approximates; with visibility off, or size 0, nothing changes (no
//! random number is drawn). The environment
//! integral takes two samples combined by multiple importance sampling (power heuristic,
//! β = 2, Veach 1995): one from the environment distribution, one from the BRDF lobe mixture
//! (GGX visible normals + cosine). The geometry term is the scene's ([`Geometry`], as in
//! the rasterizer and the WGSL shader); for Schlick-GGX the k is the punctual one for
//! lights and the image-light one (α/2) for the environment, as in the rasterizer.
//!
//! Switches: a light with `cast_shadows = false` is never tested for occlusion, and a mesh
//! with `cast_shadows = false` is invisible to the lights' shadow rays (camera rays and
//! the environment's rays still see it) — the rasterizer's shadow-map rules. Where every
//! light and mesh casts (the default) nothing changes, not even the random sequence.
//!
//! The shading normal is the barycentric interpolation of the vertex normals, normalised,
//! as in the rasterizer; v = −ray direction. Back faces are not culled.

use super::bvh::{Bvh, Hit};
use super::rng::Rng;
use crate::brdf::lights;
use crate::brdf::sampling::{BrdfLobes, Onb, pdf_brdf, sample_brdf};
use crate::brdf::sheen;
use crate::brdf::transmission;
use crate::brdf::{BrdfParams, Geometry, KMode, eval_cos};
use crate::env::EnvDistribution;
use crate::env::EnvMap;
use crate::scene::{Light, Material, Scene};
use crate::texture::TexTri;
use crate::texture::TextureSet;
use glam::{Mat3, Vec2, Vec3, Vec4};
use std::sync::Arc;

/// Everything the estimator reads, built once per render.
pub struct Prepared<'a> {
    pub bvh: Bvh,
    /// World-space vertex positions per triangle (the BVH's input order).
    tris: Vec<[Vec3; 3]>,
    /// World-space vertex normals per triangle (unit, or zero where the mesh has none).
    normals: Vec<[Vec3; 3]>,
    material: Vec<u32>,
    /// Per triangle, when the scene is textured: vertex uvs and world tangents.
    tex: Vec<TexTri>,
    /// Some material is alpha-masked (rays then test alpha at every candidate hit).
    masked_any: bool,
    /// Per triangle: its mesh casts shadows (`Mesh::cast_shadows`); empty when every
    /// mesh does.
    casts: Vec<bool>,
    materials: Vec<Material>,
    textures: Arc<TextureSet>,
    brdf: Vec<BrdfParams>,
    /// Per material, the sheen lobe's albedo table (KHR_materials_sheen; `None`: no sheen).
    sheen: Vec<Option<[f32; sheen::SHEEN_NODES]>>,
    emissive: Vec<Vec3>,
    lights: Vec<Light>,
    env: &'a EnvMap,
    env_dist: Option<EnvDistribution>,
    background: bool,
    pub visibility: bool,
    /// The scene's specular geometry term.
    geometry: Geometry,
    /// Camera: eye, forward (unit), near distance.
    eye: Vec3,
    forward: Vec3,
    near: f32,
}

impl<'a> Prepared<'a> {
    /// Transform every mesh to world space, build the BVH and the environment distribution.
    pub fn new(scene: &Scene, env: &'a EnvMap, visibility: bool) -> Self {
        let n_tris = scene.triangle_count();
        let mut tris = Vec::with_capacity(n_tris);
        let mut normals = Vec::with_capacity(n_tris);
        let mut material = Vec::with_capacity(n_tris);
        let all_cast = scene.meshes.iter().all(|m| m.cast_shadows.0);
        let mut casts = Vec::new();
        let textured = scene.is_textured();
        let mut tex = Vec::new();
        for mesh in &scene.meshes {
            let m = mesh.transform;
            let nm: Mat3 = mesh.normal_matrix();
            let has_normals = mesh.normals.len() == mesh.positions.len();
            let world: Vec<Vec3> = mesh
                .positions
                .iter()
                .map(|&p| m.transform_point3(p))
                .collect();
            let wn: Vec<Vec3> = if has_normals {
                mesh.normals
                    .iter()
                    .map(|&n| (nm * n).normalize_or_zero())
                    .collect()
            } else {
                Vec::new()
            };
            let m3 = Mat3::from_mat4(m);
            let wt: Vec<Vec4> = if mesh.tangents.len() == mesh.positions.len() {
                mesh.tangents
                    .iter()
                    .map(|t| (m3 * t.truncate()).normalize_or_zero().extend(t.w))
                    .collect()
            } else {
                Vec::new()
            };
            for idx in &mesh.indices {
                let [a, b, c] = idx.map(|i| i as usize);
                if a >= world.len() || b >= world.len() || c >= world.len() {
                    continue;
                }
                tris.push([world[a], world[b], world[c]]);
                normals.push(if has_normals {
                    [wn[a], wn[b], wn[c]]
                } else {
                    [Vec3::ZERO; 3]
                });
                material.push(mesh.material);
                if !all_cast {
                    casts.push(mesh.cast_shadows.0);
                }
                if textured {
                    tex.push(TexTri {
                        uv: [a, b, c].map(|i| mesh.uvs.get(i).copied().unwrap_or_default()),
                        uv1: [a, b, c].map(|i| mesh.uvs1.get(i).copied().unwrap_or_default()),
                        t: [a, b, c].map(|i| wt.get(i).copied().unwrap_or_default()),
                        color: [a, b, c].map(|i| mesh.colors.get(i).copied().unwrap_or(Vec3::ONE)),
                    });
                }
            }
        }
        let bvh = Bvh::build(&tris);
        let (brdf, emissive) = scene
            .materials
            .iter()
            .map(|m| {
                let mut p = BrdfParams::from_material(m);
                // KHR_materials_transmission: the Lambert lobe keeps 1 − t.
                p.diffuse *= 1.0 - transmission::weight(m);
                (p, m.emissive.max(Vec3::ZERO))
            })
            .unzip();
        let env_dist = if scene.environment.lighting {
            EnvDistribution::new(env)
        } else {
            None
        };
        let (_, _, back) = scene.camera.basis();
        Self {
            bvh,
            tris,
            normals,
            material,
            tex,
            masked_any: scene.has_alpha_masks(),
            casts,
            materials: scene.materials.clone(),
            textures: scene.textures.clone(),
            brdf,
            sheen: scene
                .materials
                .iter()
                .map(|m| sheen::has_sheen(m).then(|| sheen::sheen_albedo_nodes(m.sheen_roughness)))
                .collect(),
            emissive,
            lights: scene.lights.clone(),
            env,
            env_dist,
            background: scene.environment.background,
            visibility,
            geometry: scene.geometry,
            eye: scene.camera.eye,
            forward: -back,
            near: scene.camera.near,
        }
    }

    /// One sample of the radiance arriving at the eye along unit direction `dir`.
    pub fn radiance(&self, dir: Vec3, rng: &mut Rng) -> Vec3 {
        // The rasterizer clips at the near plane (view depth = near): start there.
        let t_min = self.t_near(dir);
        self.radiance_past(dir, t_min, rng, 0)
    }

    /// [`Self::radiance`] from the first surface past distance `t_min` along the camera
    /// ray; `layer` alpha-blended surfaces were already passed.
    ///
    /// An alpha-blended surface of alpha α at the hit (factor × the base colour map's alpha)
    /// gives α × its one-bounce shading + (1 − α) × what the same ray finds past it — the
    /// deterministic split of the rasterizer's "over", front to back (at most
    /// [`MAX_BLEND_LAYERS`] layers; past that the rest is the last layer's alone). Shadow
    /// and environment rays see blended surfaces as opaque, as the rasterizer's shadow maps
    /// do.
    fn radiance_past(&self, dir: Vec3, t_min: f32, rng: &mut Rng, layer: u32) -> Vec3 {
        let hit = self
            .bvh
            .intersect_with(self.eye, dir, t_min, f32::INFINITY, |p, b1, b2| {
                self.covers(p, b1, b2)
            });
        self.radiance_hit(dir, hit, rng, layer)
    }

    /// The camera's near distance along unit direction `dir` (where [`Self::radiance`]
    /// starts its ray).
    pub fn t_near(&self, dir: Vec3) -> f32 {
        self.near / dir.dot(self.forward).max(1e-6)
    }

    /// The first hits of up to 8 camera rays (lanes `0..n` of `dirs`, unit directions) in
    /// one 8-ray traversal ([`Bvh::intersect8_from`]): lane i is what [`Self::radiance`]
    /// finds first along `dirs[i]`, except where two triangles are hit at exactly the same
    /// distance (see `intersect8_from`). [`Self::radiance_from`] shades each.
    pub fn first_hits8(&self, dirs: &[Vec3; 8], n: usize) -> [Option<Hit>; 8] {
        let t_min: [f32; 8] = std::array::from_fn(|i| self.t_near(dirs[i]));
        self.bvh
            .intersect8_from(self.eye, dirs, &t_min, n, |p, b1, b2| {
                self.covers(p, b1, b2)
            })
    }

    /// [`Self::radiance`] along `dir` given its first hit (from [`Self::first_hits8`]):
    /// the same shading, drawing the same random numbers from `rng`.
    pub fn radiance_from(&self, dir: Vec3, hit: Option<Hit>, rng: &mut Rng) -> Vec3 {
        self.radiance_hit(dir, hit, rng, 0)
    }

    /// The rest of [`Self::radiance_past`] once the ray's first accepted hit is known.
    fn radiance_hit(&self, dir: Vec3, hit: Option<Hit>, rng: &mut Rng, layer: u32) -> Vec3 {
        let Some(hit) = hit else {
            return if self.background {
                self.env.radiance(dir)
            } else {
                Vec3::ZERO
            };
        };
        let prim = hit.prim as usize;
        let [p0, p1, p2] = self.tris[prim];
        let (b0, b1, b2) = (1.0 - hit.b1 - hit.b2, hit.b1, hit.b2);
        let p = p0 * b0 + p1 * b1 + p2 * b2;
        let ng = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        let [n0, n1, n2] = self.normals[prim];
        let mut n = (n0 * b0 + n1 * b1 + n2 * b2).normalize_or_zero();
        let mat = self.material[prim] as usize;
        let Some(material) = self.materials.get(mat) else {
            return Vec3::ZERO;
        };
        // A double-sided material seen from behind: the reversed surface (normal and
        // tangent frame negated), as the rasterizer does.
        let flip = material.double_sided && ng.dot(dir) > 0.0;
        if flip {
            n = -n;
        }
        if n == Vec3::ZERO {
            // No (or cancelling) vertex normals: the geometric normal, facing the viewer.
            n = if ng.dot(dir) > 0.0 { -ng } else { ng };
        }
        let v = -dir;
        // The clear coat's normal: the interpolated one, or its own map's
        // (clearcoatNormalTexture).
        let mut n_coat = n;
        let textured;
        // Untextured scenes (no maps, no vertex colours) keep the per-material constants.
        let (params, mut l_out, ao, base_metal, layers) = if self.tex.is_empty() {
            let bm = (material.base_color, material.metallic);
            let layers = Layers::of(material);
            (&self.brdf[mat], self.emissive[mat], 1.0, bm, layers)
        } else {
            let t = self.textured(prim, material, [b0, b1, b2], n, flip);
            n = t.n;
            n_coat = t.n_coat;
            textured = t.params;
            (&textured, t.emissive, t.ao, (t.base, t.metallic), t.layers)
        };
        // Shadow-ray origin: off the surface along the geometric normal, on the side of l.
        let eps = 1e-4 * (1.0 + p.abs().max_element());
        let origin = |l: Vec3| {
            if ng.dot(l) >= 0.0 {
                p + ng * eps
            } else {
                p - ng * eps
            }
        };

        // KHR_materials_clearcoat: f = f_base · (1 − w) + w · coat lobe (brdf::coat_fresnel);
        // the emission is below the coat too.
        let coat = (material.clearcoat > 0.0).then(|| {
            let w = layers.clearcoat * crate::brdf::coat_fresnel(n_coat.dot(v));
            (w, BrdfParams::coat(layers.clearcoat_roughness))
        });
        // KHR_materials_sheen (brdf::sheen): f = f_below · (1 − max(colour)·E(n·v)) +
        // colour · D V (n·l), on the base's normal, below the coat.
        let nv_s = crate::brdf::shading_nv(n.dot(v));
        let sh = self.sheen[mat].as_ref().map(|nodes| {
            // sheenRoughnessTexture: E and α at the hit's roughness (the table over
            // roughness, as the rasterizer).
            let (e, r) = match layers.sheen_roughness {
                Some(r) => (sheen::sheen_albedo_rough(r, nv_s), r),
                None => (
                    sheen::sheen_albedo_lookup(nodes, nv_s),
                    material.sheen_roughness,
                ),
            };
            (
                layers.sheen_color * sheen::sheen_norm(e),
                sheen::sheen_alpha(r),
                sheen::sheen_below_scale(layers.sheen_color, e),
            )
        });
        if let Some((_, _, below)) = sh {
            l_out *= below;
        }
        if let Some((w, _)) = coat {
            l_out *= 1.0 - w;
        }
        // KHR_materials_transmission (brdf::transmission): what the ray finds straight past
        // the surface, × T; below the sheen and the coat like the rest.
        let trans = if transmission::has_transmission(material) {
            let (f0, f90) = layers.fresnel;
            let mut t =
                transmission::transmitted(layers.tint, base_metal.0, base_metal.1, f0, f90, nv_s);
            if let Some((_, _, below)) = sh {
                t *= below;
            }
            if let Some((w, _)) = coat {
                t *= 1.0 - w;
            }
            t
        } else {
            Vec3::ZERO
        };
        let eval = |l: Vec3, mode: KMode| {
            let f = eval_cos(params, n, v, l, self.geometry, mode);
            let f = match &sh {
                None => f,
                Some((c, a, below)) => f * *below + *c * sheen::sheen_eval_cos(*a, n, v, nv_s, l),
            };
            match &coat {
                None => f,
                Some((w, cp)) => {
                    f * (1.0 - w) + eval_cos(cp, n_coat, v, l, self.geometry, mode) * *w
                }
            }
        };
        for light in &self.lights {
            let Some(inc) = lights::incident(light, p) else {
                continue;
            };
            let f = eval(inc.l, KMode::Punctual);
            if f == Vec3::ZERO {
                continue;
            }
            if self.visibility && light.cast_shadows {
                // The shadow ray aims at the light's centre, or, for a light with a size, at
                // a uniformly chosen direction of the cone its emitter subtends (the light's
                // shading stays the punctual closed form: only its visibility is an area's).
                let aim = if light.size > 0.0 {
                    sample_emitter(light, &inc, rng.next_2d())
                } else {
                    Some((inc.l, inc.distance))
                };
                if let Some((l, dist)) = aim {
                    let t_max = if dist.is_finite() {
                        dist * (1.0 - 1e-4) - eps
                    } else {
                        f32::INFINITY
                    };
                    if self
                        .bvh
                        .occluded_with(origin(l), l, 0.0, t_max, |p, b1, b2| {
                            self.casts_shadow(p) && self.covers(p, b1, b2)
                        })
                    {
                        continue;
                    }
                }
            }
            l_out += f * inc.irradiance;
        }

        if let Some(dist) = &self.env_dist {
            let frame = Onb::new(n);
            let lobes = BrdfLobes::new(frame.to_local(v), params.alpha, params.f0, params.diffuse);
            // With a coat, half the BRDF samples come from the coat's lobe (around n_coat).
            let coat_lobes = coat.map(|(_, cp)| {
                let fc = Onb::new(n_coat);
                (
                    fc,
                    BrdfLobes::new(fc.to_local(v), cp.alpha, cp.f0, cp.diffuse),
                )
            });
            const P_COAT: f32 = 0.5;
            // With a sheen, P_SHEEN of the BRDF samples are cosine-distributed around n.
            let p_sheen: f32 = if sh.is_some() { 0.3 } else { 0.0 };
            let pdf_rest = |l: Vec3| match &coat_lobes {
                None => pdf_brdf(&lobes, frame.to_local(l)),
                Some((fc, cl)) => {
                    P_COAT * pdf_brdf(cl, fc.to_local(l))
                        + (1.0 - P_COAT) * pdf_brdf(&lobes, frame.to_local(l))
                }
            };
            let pdf_mix = |l: Vec3| {
                if p_sheen > 0.0 {
                    p_sheen * crate::brdf::sampling::pdf_cosine_hemisphere(frame.to_local(l).z)
                        + (1.0 - p_sheen) * pdf_rest(l)
                } else {
                    pdf_rest(l)
                }
            };
            let visible = |l: Vec3| {
                !self.visibility
                    || !self
                        .bvh
                        .occluded_with(origin(l), l, 0.0, f32::INFINITY, |p, b1, b2| {
                            self.covers(p, b1, b2)
                        })
            };
            // Environment sample.
            if let Some((l, pdf_env)) = dist.sample((rng.next_f64(), rng.next_f64())) {
                let f = eval(l, KMode::Ibl);
                if f != Vec3::ZERO && visible(l) {
                    let pdf_b = pdf_mix(l);
                    let w = power_heuristic(pdf_env, pdf_b);
                    l_out += f * self.env.radiance(l) * (w / pdf_env * ao);
                }
            }
            // BRDF sample.
            let u_lobe = rng.next_f32();
            let u = rng.next_2d();
            let (l, pdf_b) = if u_lobe < p_sheen {
                let l = frame
                    .to_world(crate::brdf::sampling::sample_cosine_hemisphere(u))
                    .normalize_or_zero();
                (l, pdf_mix(l))
            } else {
                let u_lobe = if p_sheen > 0.0 {
                    (u_lobe - p_sheen) / (1.0 - p_sheen)
                } else {
                    u_lobe
                };
                let (l, pdf_b) = match &coat_lobes {
                    None => {
                        let l_local = sample_brdf(&lobes, u_lobe, u);
                        let pdf = pdf_brdf(&lobes, l_local);
                        (frame.to_world(l_local).normalize_or_zero(), pdf)
                    }
                    Some((fc, cl)) => {
                        // u_lobe picks the coat (below P_COAT) and, rescaled, the lobe inside it.
                        let l = if u_lobe < P_COAT {
                            fc.to_world(sample_brdf(cl, u_lobe / P_COAT, u))
                        } else {
                            frame.to_world(sample_brdf(
                                &lobes,
                                (u_lobe - P_COAT) / (1.0 - P_COAT),
                                u,
                            ))
                        };
                        let l = l.normalize_or_zero();
                        (l, pdf_mix(l))
                    }
                };
                if p_sheen > 0.0 {
                    (l, pdf_mix(l))
                } else {
                    (l, pdf_b)
                }
            };
            if pdf_b > 0.0 {
                let f = eval(l, KMode::Ibl);
                if f != Vec3::ZERO && visible(l) {
                    let pdf_env = dist.pdf(l);
                    let w = power_heuristic(pdf_b, pdf_env);
                    l_out += f * self.env.radiance(l) * (w / pdf_b * ao);
                }
            }
        } else {
            // Unused random numbers keep the sequence per sample fixed.
            let _ = (
                rng.next_f64(),
                rng.next_f64(),
                rng.next_f32(),
                rng.next_2d(),
            );
        }
        if material.is_blended() && layer < MAX_BLEND_LAYERS {
            // A transmissive material that is not alpha-blended covers fully.
            let a = if material.blend {
                self.alpha_at(prim, hit.b1, hit.b2).clamp(0.0, 1.0)
            } else {
                1.0
            };
            if a < 1.0 || trans != Vec3::ZERO {
                // NaN alpha clamps to NaN: treated as 0 (fully see-through), like the
                // rasterizer, which keeps no fragment of NaN alpha.
                let a = if a.is_nan() { 0.0 } else { a };
                let past = hit.t * (1.0 + 1e-5) + 1e-6;
                let behind = self.radiance_past(dir, past, rng, layer + 1);
                if trans == Vec3::ZERO {
                    return l_out * a + behind * (1.0 - a);
                }
                return (l_out + trans * behind) * a + behind * (1.0 - a);
            }
        }
        l_out
    }
}

/// Half-angle cosine of the cone an emitter with a size subtends from `p` (directional:
/// half its angular diameter; sphere of radius `size` at `distance`), or `None` when `p` is
/// inside the sphere (every direction reaches it).
fn emitter_cos_max(light: &Light, distance: f32) -> Option<f64> {
    match light.kind {
        crate::scene::LightKind::Directional { .. } => Some(
            (f64::from(light.size) * 0.5)
                .min(std::f64::consts::FRAC_PI_4)
                .cos(),
        ),
        _ => {
            let (r, d) = (f64::from(light.size), f64::from(distance));
            if d <= r || d.is_nan() {
                return None;
            }
            let sin = r / d;
            Some((1.0 - sin * sin).max(0.0).sqrt())
        }
    }
}

/// A shadow-ray direction towards the emitter of a light with a size (a sphere of radius
/// `light.size` for point and spot lights, a disk of angular diameter `light.size` for a
/// directional one), uniform over the cone it subtends from the shaded point (`inc` is
/// the light's [`lights::incident`] there), with the distance to the
/// emitter's surface along it (infinite for a directional light). `None`: `p` is inside the
/// sphere, nothing can occlude it. Its density is [`pdf_emitter`].
pub fn sample_emitter(light: &Light, inc: &lights::Incident, u: Vec2) -> Option<(Vec3, f32)> {
    let cos_max = emitter_cos_max(light, inc.distance)?;
    let cos = 1.0 - f64::from(u.x) * (1.0 - cos_max);
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let phi = std::f64::consts::TAU * f64::from(u.y);
    let local = Vec3::new(
        (sin * phi.cos()) as f32,
        (sin * phi.sin()) as f32,
        cos as f32,
    );
    let l = Onb::new(inc.l).to_world(local).normalize_or_zero();
    let dist = if inc.distance.is_finite() {
        // Near intersection of the ray from p along l with the sphere around the centre.
        let (d, r) = (f64::from(inc.distance), f64::from(light.size));
        let disc = (r * r - d * d * sin * sin).max(0.0);
        (d * cos - disc.sqrt()) as f32
    } else {
        f32::INFINITY
    };
    Some((l, dist))
}

/// Density (per steradian) of [`sample_emitter`]'s directions: 1 / the cone's solid angle.
pub fn pdf_emitter(light: &Light, distance: f32) -> f64 {
    emitter_cos_max(light, distance).map_or(0.0, |c| {
        1.0 / (std::f64::consts::TAU * (1.0 - c).max(f64::MIN_POSITIVE))
    })
}

impl Prepared<'_> {
    /// True when triangle `prim` occludes the lights (its mesh casts shadows).
    #[inline]
    fn casts_shadow(&self, prim: u32) -> bool {
        self.casts.get(prim as usize).copied().unwrap_or(true)
    }

    /// True when triangle `prim` is there at barycentrics (1 − b1 − b2, b1, b2): always,
    /// unless its material is alpha-masked and the alpha there (factor × the base colour
    /// map's alpha, level 0, through the slot's uv transform) is below the cutoff — the
    /// rasterizer's test, for camera and shadow rays alike.
    #[inline]
    fn covers(&self, prim: u32, b1: f32, b2: f32) -> bool {
        if !self.masked_any {
            return true;
        }
        let prim = prim as usize;
        let Some(m) = self.materials.get(self.material[prim] as usize) else {
            return true;
        };
        let Some(cutoff) = m.alpha_cutoff else {
            return true;
        };
        self.alpha_at(prim, b1, b2) >= cutoff
    }

    /// Triangle `prim`'s alpha at barycentrics (1 − b1 − b2, b1, b2): factor × the base
    /// colour map's alpha (level 0, through the slot's uv transform); the factor alone in
    /// untextured scenes.
    fn alpha_at(&self, prim: usize, b1: f32, b2: f32) -> f32 {
        let Some(m) = self.materials.get(self.material[prim] as usize) else {
            return 1.0;
        };
        let Some(tt) = self.tex.get(prim) else {
            return m.alpha;
        };
        let base = crate::scene::slot::BASE_COLOR;
        let set = if m.tex_coords[base] == 1 {
            &tt.uv1
        } else {
            &tt.uv
        };
        let uv = set[0] * (1.0 - b1 - b2) + set[1] * b1 + set[2] * b2;
        let uv = m.uv_transforms[base].transform_point2(uv);
        let tex = m.textures.base_color.unwrap_or(TextureSet::WHITE);
        m.alpha
            * self
                .textures
                .sample_alpha_grad(tex, uv, Vec2::ZERO, Vec2::ZERO)
    }
}

/// Alpha-blended surfaces a camera ray passes through at most (the rasterizer keeps every
/// layer; 16 is past any test scene's depth complexity).
pub const MAX_BLEND_LAYERS: u32 = 16;

/// The layers' values at a hit: the material's factors, × the extension textures at a
/// textured hit (`Prepared::textured`). Clear-coat weight (clamped, not yet × the coat
/// Fresnel) and roughness, sheen colour, transmission's t · A and the transmitted share's
/// dielectric Fresnel (F0_d, f90_d).
struct Layers {
    clearcoat: f32,
    clearcoat_roughness: f32,
    sheen_color: Vec3,
    /// The sheen roughness where a sheenRoughnessTexture gives it (factor × texel; `None`:
    /// the material's, with its own albedo table).
    sheen_roughness: Option<f32>,
    tint: Vec3,
    fresnel: (Vec3, f32),
}

impl Layers {
    fn of(m: &Material) -> Self {
        Self {
            clearcoat: m.clearcoat.min(1.0),
            clearcoat_roughness: m.clearcoat_roughness,
            sheen_color: m.sheen_color,
            sheen_roughness: None,
            tint: transmission::tint(m),
            fresnel: transmission::dielectric_fresnel(m),
        }
    }
}

/// A textured hit's material (see DESIGN.md, "Textures").
struct TexturedHit {
    /// The coat's normal and the layers' values at the hit.
    n_coat: Vec3,
    layers: Layers,
    params: BrdfParams,
    /// Base colour and metallic at the hit (what transmission reads).
    base: Vec3,
    metallic: f32,
    emissive: Vec3,
    n: Vec3,
    ao: f32,
}

impl Prepared<'_> {
    /// Textures at a hit: level 0, bilinear (the surface's true texture function; the
    /// stratified pixel-area sampling integrates it over the pixel, which is what the
    /// rasterizer's mip levels approximate). `n` is the shading normal (already flipped
    /// for a double-sided back face; `flip` then negates the tangent frame too).
    fn textured(&self, prim: usize, m: &Material, b: [f32; 3], n: Vec3, flip: bool) -> TexturedHit {
        let tt = &self.tex[prim];
        let uv = tt.uv[0] * b[0] + tt.uv[1] * b[1] + tt.uv[2] * b[2];
        let uv1 = tt.uv1[0] * b[0] + tt.uv1[1] * b[1] + tt.uv1[2] * b[2];
        // Each slot reads its coordinate set (glTF texCoord) at its own transformed uv
        // (KHR_texture_transform; identity else).
        let s = |tex: Option<u32>, k: usize| {
            let uv = if m.tex_coords[k] == 1 { uv1 } else { uv };
            let uv = m.uv_transforms[k].transform_point2(uv);
            tex.map(|t| self.textures.sample_grad(t, uv, Vec2::ZERO, Vec2::ZERO))
        };
        use crate::scene::slot;
        let tx = &m.textures;
        let color = tt.color[0] * b[0] + tt.color[1] * b[1] + tt.color[2] * b[2];
        let base = m.base_color * s(tx.base_color, slot::BASE_COLOR).unwrap_or(Vec3::ONE) * color;
        let mr = s(tx.metallic_roughness, slot::METALLIC_ROUGHNESS).unwrap_or(Vec3::ONE);
        let emissive = m.emissive * s(tx.emissive, slot::EMISSIVE).unwrap_or(Vec3::ONE);
        let ao = s(tx.occlusion, slot::OCCLUSION)
            .map_or(1.0, |o| m.occlusion_strength.mul_add(o.x - 1.0, 1.0));
        let tw = tt.t[0] * b[0] + tt.t[1] * b[1] + tt.t[2] * b[2];
        let tw = if flip { -tw } else { tw };
        let map_normal = |t: Vec3, scale: f32| {
            let sign = if tw.w < 0.0 { -1.0 } else { 1.0 };
            let tn = Vec3::new(
                t.x.mul_add(2.0, -1.0) * scale,
                t.y.mul_add(2.0, -1.0) * scale,
                t.z.mul_add(2.0, -1.0),
            );
            crate::brdf::surface::normal_map(n, tw.truncate(), sign, tn)
        };
        let n_base = n;
        let n = s(tx.normal, slot::NORMAL).map_or(n, |t| map_normal(t, m.normal_scale));
        // The material extensions' textures, each × its factor (glTF KHR_materials_*).
        let mut layers = Layers::of(m);
        let n_coat = s(tx.clearcoat_normal, slot::CLEARCOAT_NORMAL)
            .map_or(n_base, |t| map_normal(t, m.clearcoat_normal_scale));
        if let Some(t) = s(tx.clearcoat, slot::CLEARCOAT) {
            layers.clearcoat *= t.x;
        }
        if let Some(t) = s(tx.clearcoat_roughness, slot::CLEARCOAT_ROUGHNESS) {
            layers.clearcoat_roughness *= t.y;
        }
        if let Some(t) = s(tx.sheen_color, slot::SHEEN_COLOR) {
            layers.sheen_color *= t;
        }
        if let Some(t) = s(tx.sheen_roughness, slot::SHEEN_ROUGHNESS) {
            layers.sheen_roughness = Some(m.sheen_roughness * t.x);
        }
        let spec_w = s(tx.specular, slot::SPECULAR).map(|t| t.x);
        let spec_c = s(tx.specular_color, slot::SPECULAR_COLOR);
        let d = match spec_c {
            Some(t) => crate::brdf::dielectric_f0_with(
                crate::brdf::ior_or_reflectance_f0(m),
                m.specular_color * t,
            ),
            None => crate::brdf::dielectric_f0(m),
        };
        let w = spec_w.map_or(m.specular, |t| m.specular * t);
        if spec_w.is_some() || spec_c.is_some() {
            let wc = w.clamp(0.0, 1.0);
            layers.fresnel = (d * wc, crate::brdf::f90_of(d.x + d.y + d.z) * wc);
        }
        let trans_t = s(tx.transmission, slot::TRANSMISSION).map(|t| t.x);
        let tw_t = trans_t.map_or(transmission::weight(m), |x| transmission::weight(m) * x);
        if let Some(th) = s(tx.thickness, slot::THICKNESS) {
            let a = transmission::attenuation(
                m.attenuation_color,
                m.attenuation_distance,
                m.thickness * th.y,
            );
            layers.tint = a * tw_t;
        } else if let Some(x) = trans_t {
            layers.tint *= x;
        }
        let mut params =
            BrdfParams::with_specular(base, m.metallic * mr.z, m.roughness * mr.y, d, w);
        params.diffuse *= 1.0 - tw_t;
        TexturedHit {
            n_coat,
            layers,
            params,
            base,
            metallic: m.metallic * mr.z,
            emissive: emissive.max(Vec3::ZERO),
            n,
            ao,
        }
    }
}

/// Veach's power heuristic (β = 2) weight of strategy `a` against `b` (one sample each).
#[inline]
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2.is_infinite() {
        return 1.0;
    }
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}
