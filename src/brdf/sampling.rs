//! The sampling strategies shared by the path tracer, the importance-sampled image light
//! and the image-light preparation (prefiltering, the DFG table).
//!
//! Takes: uniform numbers in [0, 1)², a view direction and roughness. Produces: directions
//! with their probability densities **in solid angle**. Every `sample_*` sits directly
//! above its `pdf_*`, and the two are checked against each other by chi-square tests
//! (`tests/pathtrace.rs`): a density that does not match its sampler biases multiple
//! importance sampling silently, so neither is trusted alone.
//!
//! Local frames are z-up: the shading normal is +z ([`Onb`]).
//!
//! - uniform sphere: pdf = 1/4π (the environment distribution of a uniform map).
//! - cosine hemisphere (Shirley–Chiu concentric disk, lifted): pdf = cos θ / π.
//! - GGX visible normals (Heitz 2018, "Sampling the GGX Distribution of Visible Normals"):
//!   h ~ D_v(h) = G1(v) max(0, v·h) D(h) / v_z with the exact Smith G1 of GGX (the sampler's
//!   own normalisation, independent of the Schlick-GGX G that the BRDF uses); reflected
//!   l = 2(v·h)h − v has pdf D_v(h) / (4 v·h).
//! - the BRDF mixture of the two lobes ([`sample_brdf`] / [`pdf_brdf`]).
//! - Hammersley points and GGX half vectors in f64 for the prefilter and the DFG table.
//!
//! The environment map's own distribution is prepared data of the map:
//! `env::distribution`.

use super::ggx_d;
use glam::{DVec3, Vec2, Vec3};
use std::f32::consts::PI;

/// An orthonormal frame around a unit normal (Duff et al. 2017, via glam).
#[derive(Clone, Copy, Debug)]
pub struct Onb {
    pub t: Vec3,
    pub b: Vec3,
    pub n: Vec3,
}

impl Onb {
    pub fn new(n: Vec3) -> Self {
        let (t, b) = n.any_orthonormal_pair();
        Self { t, b, n }
    }
    #[inline]
    pub fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.t), d.dot(self.b), d.dot(self.n))
    }
    #[inline]
    pub fn to_world(&self, d: Vec3) -> Vec3 {
        self.t * d.x + self.b * d.y + self.n * d.z
    }
}

// ---------------------------------------------------------------------------------------
// uniform sphere

pub fn sample_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

pub fn pdf_uniform_sphere() -> f32 {
    1.0 / (4.0 * PI)
}

// ---------------------------------------------------------------------------------------
// cosine hemisphere (local, z up)

/// Shirley–Chiu concentric map of [0, 1)² onto the unit disk (area preserving).
pub fn sample_concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, PI / 4.0 * (o.y / o.x))
    } else {
        (o.y, PI / 2.0 - PI / 4.0 * (o.x / o.y))
    };
    let (s, c) = theta.sin_cos();
    Vec2::new(r * c, r * s)
}

pub fn sample_cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = sample_concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Density of [`sample_cosine_hemisphere`] at a local direction with z = `cos_theta`.
pub fn pdf_cosine_hemisphere(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) / PI
}

// ---------------------------------------------------------------------------------------
// GGX visible normals (local, z up; isotropic α)

/// Exact Smith masking of GGX for a local direction with z > 0.
#[inline]
pub fn smith_g1_ggx(w: Vec3, alpha: f32) -> f32 {
    let z = w.z;
    if z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    2.0 * z / (z + (a2 * (w.x * w.x + w.y * w.y) + z * z).sqrt())
}

/// A microfacet normal h drawn from the distribution of normals visible from `v`
/// (local, v.z > 0), Heitz 2018, listing 1.
pub fn sample_ggx_vndf(v: Vec3, alpha: f32, u: Vec2) -> Vec3 {
    let vh = Vec3::new(alpha * v.x, alpha * v.y, v.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 {
        Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u.x.sqrt();
    let (sp, cp) = (2.0 * PI * u.y).sin_cos();
    let p1 = r * cp;
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * (r * sp);
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalize()
}

/// Density of [`sample_ggx_vndf`] over microfacet normals h (solid angle of h).
pub fn pdf_ggx_vndf(v: Vec3, h: Vec3, alpha: f32) -> f32 {
    if v.z <= 0.0 || h.z <= 0.0 {
        return 0.0;
    }
    let vh = v.dot(h);
    if vh <= 0.0 {
        return 0.0;
    }
    smith_g1_ggx(v, alpha) * vh * ggx_d(h.z, alpha) / v.z
}

/// An incident direction l: `v` reflected about a visible GGX normal. May point below the
/// surface (the BRDF is zero there; the sample still counts).
pub fn sample_ggx_reflect(v: Vec3, alpha: f32, u: Vec2) -> Vec3 {
    let h = sample_ggx_vndf(v, alpha, u);
    (2.0 * v.dot(h) * h - v).normalize_or_zero()
}

/// Density of [`sample_ggx_reflect`] over l (solid angle): D_v(h) / (4 v·h),
/// h = normalize(v + l), which simplifies to G1(v) D(h) / (4 v_z).
pub fn pdf_ggx_reflect(v: Vec3, l: Vec3, alpha: f32) -> f32 {
    let h = (v + l).normalize_or_zero();
    if v.z <= 0.0 || h.z <= 0.0 || v.dot(h) <= 0.0 {
        return 0.0;
    }
    smith_g1_ggx(v, alpha) * ggx_d(h.z, alpha) / (4.0 * v.z)
}

// ---------------------------------------------------------------------------------------
// the BRDF mixture: GGX VNDF for the specular lobe, cosine for the diffuse lobe

/// The lobe mixture the integrator samples the BRDF with, in a local frame where the
/// shading normal is +z. `v` is the view direction used for sampling: if the real view is
/// below the shading hemisphere (interpolated normals at silhouettes) its z is mirrored, so
/// the sampler stays defined; the density is that of what is actually sampled, so the
/// estimator stays unbiased.
#[derive(Clone, Copy, Debug)]
pub struct BrdfLobes {
    pub v: Vec3,
    pub alpha: f32,
    /// Probability of sampling the specular lobe.
    pub p_spec: f32,
}

impl BrdfLobes {
    /// `f0`, `diffuse`: the material's; the specular probability is the luminance of the
    /// Fresnel-weighted albedo estimate F(n·v) against diffuse·(1 − F(n·v)), kept in
    /// [0.1, 0.9] so both lobes always cover their directions.
    pub fn new(v_local: Vec3, alpha: f32, f0: Vec3, diffuse: Vec3) -> Self {
        let z = v_local.z.abs().max(1e-4);
        let v = Vec3::new(v_local.x, v_local.y, z).normalize();
        let w = (1.0 - v.z).clamp(0.0, 1.0).powi(5);
        let f = f0 + (Vec3::ONE - f0) * w;
        let ws = luminance(f);
        let wd = luminance(diffuse * (Vec3::ONE - f));
        let p = if ws + wd > 0.0 { ws / (ws + wd) } else { 0.5 };
        Self {
            v,
            alpha,
            p_spec: p.clamp(0.1, 0.9),
        }
    }
}

/// Draw l (local) from the lobe mixture: `u_lobe` picks the lobe, `u` drives it.
pub fn sample_brdf(lobes: &BrdfLobes, u_lobe: f32, u: Vec2) -> Vec3 {
    if u_lobe < lobes.p_spec {
        sample_ggx_reflect(lobes.v, lobes.alpha, u)
    } else {
        sample_cosine_hemisphere(u)
    }
}

/// Density of [`sample_brdf`] at local l: the mixture of the two lobe densities.
pub fn pdf_brdf(lobes: &BrdfLobes, l: Vec3) -> f32 {
    lobes.p_spec * pdf_ggx_reflect(lobes.v, l, lobes.alpha)
        + (1.0 - lobes.p_spec) * pdf_cosine_hemisphere(l.z)
}

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

// ---------------------------------------------------------------------------------------
// low-discrepancy points and GGX half vectors, f64 (prefilter and DFG integration)

/// Radical inverse in base 2 (the Hammersley set's second coordinate).
#[inline]
pub fn radical_inverse(i: u32) -> f64 {
    i.reverse_bits() as f64 / 4_294_967_296.0
}

/// The i-th of n Hammersley points in [0, 1)².
#[inline]
pub fn hammersley(i: u32, n: u32) -> (f64, f64) {
    ((i as f64 + 0.5) / n as f64, radical_inverse(i))
}

/// GGX-distributed half vector around +Z for (ξ1, ξ2): pdf(h) = D(h)·(n·h).
#[inline]
pub fn sample_ggx_h(xi: (f64, f64), alpha: f64) -> DVec3 {
    let phi = 2.0 * std::f64::consts::PI * xi.0;
    let a2 = alpha * alpha;
    let cos_t = ((1.0 - xi.1) / (1.0 + (a2 - 1.0) * xi.1)).max(0.0).sqrt();
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t)
}
