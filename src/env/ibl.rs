//! The prepared image lighting and the interface the shaders call: [`Ibl::shade8`] per 8
//! pixels, [`Ibl::background8`] for the backdrop, and the pieces (cube lookups, prefiltered
//! specular, irradiance, DFG) each as an 8-lane function next to its scalar f32 twin and its
//! f64 oracle.
//!
//! Takes: a scene [`Environment`] and [`IblSettings`]. Produces: [`Ibl`] (the cleaned full
//! resolution equirect for the path tracer, the radiance cube with mips, the prefiltered
//! specular levels, SH9 and optionally an irradiance cube, the DFG table) and a
//! [`PrepareReport`]. Built once per scene, cached on disk ([`super::cache`]).
//!
//! Shading (split sum, per colour channel, r = reflect(−v, n) = 2(n·v)n − v):
//!
//! ```text
//! (A, B)   = DFG(n·v, roughness)            E = F0·A + f90·B (specular directional albedo)
//! comp     = 1 + F0·(1/(A+B) − 1)  if multiscatter, else 1
//! specular = prefiltered(r, lod = roughness·(N−1)) · E · comp
//! diffuse  = c_diff · irradiance(n)/π · (1 − E·comp)
//! ```
//! The diffuse weight: the BRDF weights Lambert by (1 − F(l·h)) per light direction; under
//! image light we weight it by 1 − (the specular lobe's total directional albedo), i.e.
//! diffuse gets exactly the energy the specular lobe does not reflect. This is Filament's
//! `(1 − E)` with the multiscatter factor included, so the white furnace gives exactly 1 for
//! every F0 and roughness (a white dielectric neither gains nor loses energy); Filament's
//! plain `(1 − E)` gains E·(comp − 1) ≤ 0.04·(1/E_ss − 1)·E, up to about 2% at grazing
//! angles for F0 = 0.04. (Integrating the BRDF's own (1 − F(l·h)) Lambert weight instead
//! gives a white Lambert albedo below 1 by up to a few per cent at grazing angles; the
//! split-sum form is the one that conserves energy by construction.)
//!
//! Background: the equirectangular map itself, bilinear — exactly what the path tracer
//! sees. (It was the cube's mip 0 at first; the cube's area-averaged conversion blurs a
//! sharp bright window, which made the background the largest error against the reference:
//! on `spheres` IBL-only, 384×216, RMSE 1.47 came mostly from background pixels.)
//!
//! A uniform environment (`EnvSource::Color`) builds no cube: prefiltered radiance is the
//! constant, irradiance is exactly π·L, and only the DFG table is computed.

use super::cache::{self, CacheStatus};
use super::cubemap::{CubeMips, Faces, Rgba32f, radiance_cube};
use super::dfg::DfgLut;
use super::prefilter;
use super::sh::{self, Sh9};
use super::{EnvMap, load};
use crate::error::{Error, Result};
use crate::scene::{EnvSource, Environment};
use crate::shade::brdf::{BrdfParams, BrdfParams8, shading_nv};
use crate::simd::{F8, V3x8, select, splat};
use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The stored cube texel format (chosen by measurement, see [`super::cubemap`]).
pub type CubeTexel = Rgba32f;

/// Samples per DFG table texel (Hammersley, deterministic).
pub const DFG_SAMPLES: u32 = 1024;

/// Largest radiance cube face accepted.
pub const MAX_FACE: u32 = 2048;

/// How diffuse irradiance is represented.
#[derive(Clone, Debug, PartialEq)]
pub enum DiffuseMode {
    /// Order-2 spherical harmonics (9 coefficients per channel).
    Sh9,
    /// An irradiance cubemap of `irradiance_face_size` (exact cosine convolution).
    Cubemap,
}

/// The quality knobs of image lighting.
#[derive(Clone, Debug, PartialEq)]
pub struct IblSettings {
    /// Radiance cube face size (power of two).
    pub face_size: u32,
    /// Prefiltered specular levels: level m is roughness m/(N−1).
    pub specular_mips: u32,
    /// GGX samples per prefiltered texel (filtered importance sampling).
    pub prefilter_samples: u32,
    pub diffuse: DiffuseMode,
    /// Irradiance cube face size (power of two), used when `diffuse` is `Cubemap`.
    pub irradiance_face_size: u32,
    /// DFG table size (lut_size² texels over n·v × roughness).
    pub lut_size: u32,
    /// Multiple-scattering energy compensation on the specular.
    pub multiscatter: bool,
}

impl Default for IblSettings {
    /// 128² faces: 512 texels around the horizon, the shared maps' own resolution (a larger
    /// cube only interpolates). 6 specular levels: roughness steps of 0.2, level sizes
    /// 128..4. 1024 samples with filtered importance sampling: FIS's over-blur bias shrinks
    /// with the count (measured vs brute force on studio: worst 0.3 at 256, 0.16 at 1024,
    /// 0.06 at 8192); the result is cached, so the extra build time is paid once.
    /// Diffuse from the 32² irradiance cube, not SH9: SH9 rings near small bright lights (up
    /// to 9% of the peak on studio). Measured on `spheres` (IBL only, 384×216, vs the
    /// 256-spp reference at pixel centres): FLIP mean 0.096 with SH9, 0.065 with the cube,
    /// for +7% instructions per frame (631 M → 674 M at 1080p). 64² DFG: the table is smooth, bilinear
    /// error ≪ 1% away from grazing n·v. Multiscatter off (see below); with it on, rough
    /// metals keep the ~40–70% of their energy single scattering loses (F0 = 1, roughness 1).
    fn default() -> Self {
        Self {
            face_size: 128,
            specular_mips: 6,
            prefilter_samples: 1024,
            diffuse: DiffuseMode::Cubemap,
            irradiance_face_size: 32,
            lut_size: 64,
            // Off by default: the compensation adds the energy of multiple microfacet
            // bounces, which the single-scattering BRDF of the path-traced reference does
            // not have. Measured on `spheres` (IBL only, 384×216): with it, rough metals
            // render up to 3× brighter than the reference (E_ss = 0.31 at roughness 1,
            // n·v = 1, k = α/2) and relMSE rises from 0.10 to 0.25. On: the furnace-exact look.
            multiscatter: false,
        }
    }
}

impl IblSettings {
    /// Refuse settings the builders cannot honour (one-line errors naming the setting).
    pub fn validate(&self) -> Result<()> {
        let pow2 = |name: &str, v: u32, max: u32| {
            if v == 0 || !v.is_power_of_two() || v > max {
                Err(Error::invalid(format!(
                    "ibl {name} = {v} must be a power of two in 1..={max}"
                )))
            } else {
                Ok(())
            }
        };
        pow2("face_size", self.face_size, MAX_FACE)?;
        pow2("irradiance_face_size", self.irradiance_face_size, 256)?;
        if !(1..=16).contains(&self.specular_mips) {
            return Err(Error::invalid(format!(
                "ibl specular_mips = {} must be in 1..=16",
                self.specular_mips
            )));
        }
        if !(1..=65536).contains(&self.prefilter_samples) {
            return Err(Error::invalid(format!(
                "ibl prefilter_samples = {} must be in 1..=65536",
                self.prefilter_samples
            )));
        }
        if !(2..=1024).contains(&self.lut_size) {
            return Err(Error::invalid(format!(
                "ibl lut_size = {} must be in 2..=1024",
                self.lut_size
            )));
        }
        Ok(())
    }
}

/// What [`Ibl::prepare`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct PrepareReport {
    /// Wall time of the whole prepare (load, cache, build), seconds.
    pub seconds: f64,
    pub cache: CacheStatus,
    /// The cache file read or written, if any.
    pub cache_file: Option<PathBuf>,
    /// Repairs (cleaned texels) and cache problems (unwritable directory, corrupt file).
    pub warnings: Vec<String>,
}

/// The cubes derived from a (non-uniform) map.
#[derive(Clone, Debug, PartialEq)]
pub struct IblCubes {
    /// Radiance, mip 0 of `face_size` down to 1×1 (background and filtered importance sampling).
    pub radiance: CubeMips<CubeTexel>,
    /// Prefiltered specular, `specular_mips` levels.
    pub specular: CubeMips<CubeTexel>,
    /// Irradiance cube (only with [`DiffuseMode::Cubemap`]).
    pub irradiance: Option<CubeMips<CubeTexel>>,
}

/// Everything image lighting needs that is not the env map itself (what the cache stores).
#[derive(Clone, Debug, PartialEq)]
pub struct IblData {
    /// `None` for a uniform environment.
    pub cubes: Option<IblCubes>,
    pub sh: Sh9,
    pub lut: DfgLut,
}

impl IblData {
    /// Build from a cleaned map.
    pub fn build(env: &EnvMap, s: &IblSettings) -> Self {
        let lut = DfgLut::new(s.lut_size as usize, DFG_SAMPLES);
        let sh = Sh9::from_env(env);
        if env.is_uniform() {
            return Self {
                cubes: None,
                sh,
                lut,
            };
        }
        let n = s.face_size as usize;
        let (chain, radiance) = radiance_cube::<CubeTexel>(env, n);
        let spec = prefilter::prefilter(
            &radiance,
            &chain[0],
            s.specular_mips as usize,
            n,
            s.prefilter_samples,
        );
        let specular = CubeMips::from_levels(&spec);
        let irradiance = (s.diffuse == DiffuseMode::Cubemap).then(|| {
            let src: &Faces = chain
                .iter()
                .find(|f| f.size <= 32)
                .unwrap_or(&chain[chain.len() - 1]);
            CubeMips::from_levels(&[sh::irradiance_faces(src, s.irradiance_face_size as usize)])
        });
        Self {
            cubes: Some(IblCubes {
                radiance,
                specular,
                irradiance,
            }),
            sh,
            lut,
        }
    }
}

/// Prepared image lighting for one environment.
pub struct Ibl {
    env: EnvMap,
    settings: IblSettings,
    data: IblData,
    /// The constant radiance when the environment is uniform.
    uniform: Option<Vec3>,
}

impl Ibl {
    /// Load, clean and prepare the scene's environment, using the on-disk cache in
    /// [`cache::default_dir`].
    pub fn prepare(env: &Environment, settings: &IblSettings) -> Result<(Ibl, PrepareReport)> {
        Self::prepare_with_cache(env, settings, cache::default_dir().as_deref())
    }

    /// [`Self::prepare`] with an explicit cache directory (`None`: no cache).
    pub fn prepare_with_cache(
        env: &Environment,
        settings: &IblSettings,
        cache_dir: Option<&Path>,
    ) -> Result<(Ibl, PrepareReport)> {
        let t0 = Instant::now();
        settings.validate()?;
        let (map, mut warnings, bytes) = load::load_with_bytes(env)?;
        let mut status = CacheStatus::NotUsed;
        let mut cache_file = None;
        let data = match (&bytes, cache_dir) {
            (Some(bytes), Some(dir)) if !map.is_uniform() => {
                let key = cache::key(bytes, env, settings);
                let path = cache::file_path(dir, key);
                match cache::read(&path, key, settings) {
                    Ok(Some(d)) => {
                        status = CacheStatus::Hit;
                        cache_file = Some(path);
                        d
                    }
                    other => {
                        if let Err(msg) = other {
                            warnings.push(msg);
                        }
                        let d = IblData::build(&map, settings);
                        status = CacheStatus::Miss;
                        match cache::write(&path, key, &d) {
                            Ok(()) => cache_file = Some(path),
                            Err(msg) => warnings.push(msg),
                        }
                        d
                    }
                }
            }
            _ => IblData::build(&map, settings),
        };
        let ibl = Self::from_parts(map, settings.clone(), data);
        let report = PrepareReport {
            seconds: t0.elapsed().as_secs_f64(),
            cache: status,
            cache_file,
            warnings,
        };
        Ok((ibl, report))
    }

    /// Prepare from an already cleaned map (no cache).
    pub fn from_env_map(env: EnvMap, settings: &IblSettings) -> Result<Ibl> {
        settings.validate()?;
        let data = IblData::build(&env, settings);
        Ok(Self::from_parts(env, settings.clone(), data))
    }

    fn from_parts(env: EnvMap, settings: IblSettings, data: IblData) -> Self {
        let uniform = env.is_uniform().then(|| env.texels[0]);
        Self {
            env,
            settings,
            data,
            uniform,
        }
    }

    /// Build the IBL of an [`Environment`] whose source is a colour or map, without cache.
    pub fn uncached(env: &Environment, settings: &IblSettings) -> Result<Ibl> {
        let (map, _) = load::load_environment(env)?;
        Self::from_env_map(map, settings)
    }

    /// The cleaned full-resolution equirect (intensity applied, rotation set).
    pub fn env_map(&self) -> &EnvMap {
        &self.env
    }
    pub fn settings(&self) -> &IblSettings {
        &self.settings
    }
    pub fn data(&self) -> &IblData {
        &self.data
    }
    pub fn sh(&self) -> &Sh9 {
        &self.data.sh
    }
    pub fn lut(&self) -> &DfgLut {
        &self.data.lut
    }
    pub fn cubes(&self) -> Option<&IblCubes> {
        self.data.cubes.as_ref()
    }

    /// Level of detail in the prefiltered chain for a roughness.
    #[inline]
    fn spec_lod(&self, roughness: f32) -> f32 {
        roughness * (self.settings.specular_mips - 1) as f32
    }

    // ---- radiance cube

    /// Radiance cube lookup along `d` at `lod` (trilinear).
    pub fn sample_cube(&self, d: Vec3, lod: f32) -> Vec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample(d, lod),
            (None, u) => u.unwrap_or(Vec3::ZERO),
        }
    }
    /// [`Self::sample_cube`], 8 lanes.
    pub fn sample_cube8(&self, d: V3x8, lod: F8) -> V3x8 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample8(d, lod),
            (None, u) => V3x8::splat(u.unwrap_or(Vec3::ZERO)),
        }
    }
    /// [`Self::sample_cube`], f64 oracle.
    pub fn sample_cube_f64(&self, d: DVec3, lod: f64) -> DVec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.radiance.sample_f64(d, lod),
            (None, u) => u.unwrap_or(Vec3::ZERO).as_dvec3(),
        }
    }

    // ---- background

    /// Radiance seen along `d` (radiance cube mip 0, bilinear).
    pub fn background(&self, d: Vec3) -> Vec3 {
        self.env.radiance(d)
    }
    /// [`Self::background`], 8 lanes.
    pub fn background8(&self, d: V3x8) -> V3x8 {
        self.env.radiance8(d)
    }
    /// [`Self::background`], f64 oracle.
    pub fn background_f64(&self, d: DVec3) -> DVec3 {
        self.env.radiance_f64(d)
    }

    // ---- prefiltered specular

    /// Prefiltered radiance along reflection vector `r` for a perceptual roughness.
    pub fn specular(&self, r: Vec3, roughness: f32) -> Vec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.specular.sample(r, self.spec_lod(roughness)),
            (None, u) => u.unwrap_or(Vec3::ZERO),
        }
    }
    /// [`Self::specular`], 8 lanes.
    pub fn specular8(&self, r: V3x8, roughness: F8) -> V3x8 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c.specular.sample8(
                r,
                roughness * splat((self.settings.specular_mips - 1) as f32),
            ),
            (None, u) => V3x8::splat(u.unwrap_or(Vec3::ZERO)),
        }
    }
    /// [`Self::specular`], f64 oracle.
    pub fn specular_f64(&self, r: DVec3, roughness: f64) -> DVec3 {
        match (&self.data.cubes, self.uniform) {
            (Some(c), _) => c
                .specular
                .sample_f64(r, roughness * (self.settings.specular_mips - 1) as f64),
            (None, u) => u.unwrap_or(Vec3::ZERO).as_dvec3(),
        }
    }

    // ---- irradiance

    /// Irradiance E(n) (so Lambert albedo c reflects c·E/π).
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        if let Some(u) = self.uniform {
            return u * std::f32::consts::PI;
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample(n, 0.0),
            None => self.data.sh.irradiance(n),
        }
    }
    /// [`Self::irradiance`], 8 lanes.
    pub fn irradiance8(&self, n: V3x8) -> V3x8 {
        if let Some(u) = self.uniform {
            return V3x8::splat(u * std::f32::consts::PI);
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample_level8(n, 0),
            None => self.data.sh.irradiance8(n),
        }
    }
    /// [`Self::irradiance`], f64 oracle.
    pub fn irradiance_f64(&self, n: DVec3) -> DVec3 {
        if let Some(u) = self.uniform {
            return u.as_dvec3() * std::f64::consts::PI;
        }
        match self.data.cubes.as_ref().and_then(|c| c.irradiance.as_ref()) {
            Some(irr) => irr.sample_f64(n, 0.0),
            None => self.data.sh.irradiance_f64(n),
        }
    }

    // ---- DFG

    /// (A, B) of the split sum at (n·v, roughness).
    pub fn dfg(&self, nv: f32, roughness: f32) -> (f32, f32) {
        self.data.lut.lookup(nv, roughness)
    }
    /// [`Self::dfg`], 8 lanes.
    pub fn dfg8(&self, nv: F8, roughness: F8) -> (F8, F8) {
        self.data.lut.lookup8(nv, roughness)
    }
    /// [`Self::dfg`], f64 oracle.
    pub fn dfg_f64(&self, nv: f64, roughness: f64) -> (f64, f64) {
        self.data.lut.lookup_f64(nv, roughness)
    }

    // ---- shading

    /// The IBL contribution (diffuse + specular, split sum, multiscatter if on) for 8 pixels:
    /// outgoing radiance toward v. `nv` is the clamped n·v ([`crate::shade::brdf::shading_nv8`]).
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        let r = dominant_dir8(n, n * (splat(2.0) * n.dot(v)) - v, p.alpha);
        let (a, b) = self.dfg8(nv, p.roughness);
        let spec = self.specular8(r, p.roughness);
        let irr = self.irradiance8(n);
        let ms = self.settings.multiscatter;
        let inv_ess = if ms {
            F8::ONE / (a + b).max(splat(1e-4)) - F8::ONE
        } else {
            F8::ZERO
        };
        let inv_pi = splat(std::f32::consts::FRAC_1_PI);
        let fb = p.f90 * b;
        let chan = |f0: F8, c: F8, l: F8, e_irr: F8| {
            let e = f0.mul_add(a, fb);
            let comp = f0.mul_add(inv_ess, F8::ONE);
            let ec = e * comp;
            let wd = (F8::ONE - ec).max(F8::ZERO);
            let out = l.mul_add(ec, c * e_irr * inv_pi * wd);
            // No NaN leaves the shader (a NaN normal from upstream gives black, not NaN).
            select(out.simd_eq(out), out, F8::ZERO)
        };
        V3x8::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        )
    }

    /// [`Self::shade8`] for one pixel (n·v clamped here).
    pub fn shade(&self, p: &BrdfParams, n: Vec3, v: Vec3) -> Vec3 {
        let ndv = n.dot(v);
        let nv = shading_nv(ndv);
        let r = dominant_dir(n, n * (2.0 * ndv) - v, p.alpha);
        let (a, b) = self.dfg(nv, p.roughness);
        let spec = self.specular(r, p.roughness);
        let irr = self.irradiance(n);
        let inv_ess = if self.settings.multiscatter {
            1.0 / (a + b).max(1e-4) - 1.0
        } else {
            0.0
        };
        let fb = p.f90 * b;
        let chan = |f0: f32, c: f32, l: f32, e_irr: f32| {
            let ec = (f0 * a + fb) * (1.0 + f0 * inv_ess);
            let out = l * ec + c * e_irr * std::f32::consts::FRAC_1_PI * (1.0 - ec).max(0.0);
            if out.is_nan() { 0.0 } else { out }
        };
        Vec3::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        )
    }

    /// [`Self::shade`] in f64 (the oracle of both).
    pub fn shade_f64(&self, p: &BrdfParams, n: DVec3, v: DVec3) -> DVec3 {
        let ndv = n.dot(v);
        let nv = ndv.abs().max(crate::shade::brdf::MIN_NV as f64);
        let r = dominant_dir_f64(n, n * (2.0 * ndv) - v, p.alpha as f64);
        let rough = p.roughness as f64;
        let (a, b) = self.dfg_f64(nv, rough);
        let spec = self.specular_f64(r, rough);
        let irr = self.irradiance_f64(n);
        let inv_ess = if self.settings.multiscatter {
            1.0 / (a + b).max(1e-4) - 1.0
        } else {
            0.0
        };
        let fb = p.f90 as f64 * b;
        let chan = |f0: f64, c: f64, l: f64, e_irr: f64| {
            let ec = (f0 * a + fb) * (1.0 + f0 * inv_ess);
            l * ec + c * e_irr / std::f64::consts::PI * (1.0 - ec).max(0.0)
        };
        let (f0, c) = (p.f0.as_dvec3(), p.diffuse.as_dvec3());
        DVec3::new(
            chan(f0.x, c.x, spec.x, irr.x),
            chan(f0.y, c.y, spec.y, irr.y),
            chan(f0.z, c.z, spec.z, irr.z),
        )
    }
}

/// The lookup direction of the prefiltered radiance: the mirror direction r pulled towards
/// n as the surface gets rough (Filament's "dominant direction", after Lagarde &
/// de Rousiers 2014): s = 1 − α, d = normalize(mix(n, r, s·(√s + α))). The split sum
/// prefilters with n = v = r; a rough lobe at grazing view peaks between r and n. Measured
/// on `spheres` (IBL only, 384×216, vs the 256-spp reference at pixel centres):
/// FLIP mean 0.114 → 0.096 with SH9 diffuse (0.065 with the irradiance cube).
#[inline]
pub fn dominant_dir(n: Vec3, r: Vec3, alpha: f32) -> Vec3 {
    let s = 1.0 - alpha;
    n.lerp(r, s * (s.sqrt() + alpha)).normalize_or_zero()
}

/// [`dominant_dir`], 8 lanes.
#[inline(always)]
pub fn dominant_dir8(n: V3x8, r: V3x8, alpha: F8) -> V3x8 {
    let s = F8::ONE - alpha;
    let t = s * (s.sqrt() + alpha);
    (n + (r - n) * t).normalize_or_zero()
}

/// [`dominant_dir`], f64.
pub fn dominant_dir_f64(n: DVec3, r: DVec3, alpha: f64) -> DVec3 {
    let s = 1.0 - alpha;
    n.lerp(r, s * (s.sqrt() + alpha)).normalize_or_zero()
}

/// Shorthand for tests and tools: the IBL of an environment given by source.
pub fn environment(source: EnvSource, intensity: f32, rotation_y: f32) -> Environment {
    Environment {
        source,
        intensity,
        rotation_y,
        background: true,
        lighting: true,
    }
}

impl crate::shade::ImageLight for Ibl {
    #[inline]
    fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        Ibl::shade8(self, p, n, v, nv)
    }
    #[inline]
    fn background8(&self, d: V3x8) -> V3x8 {
        Ibl::background8(self, d)
    }
    fn env_map(&self) -> &EnvMap {
        Ibl::env_map(self)
    }
}
