//! Image-light preparation: load and clean the environment, then build (or read from the
//! on-disk cache) the cubes and tables of [`IblData`].
//!
//! Takes: a scene [`Environment`] and [`IblSettings`]. Produces: an [`Ibl`] and a
//! [`PrepareReport`] (time, cache hit or miss, warnings). Built once per scene (the build's
//! stages and their measured costs: docs/performance.md, "Cold CLI"), read back from the
//! cache otherwise.

use super::cache::{self, CacheStatus};
use super::cubemap::{CubeMips, Faces, radiance_cube};
use super::dfg::DfgLut;
use super::ibl::{CubeTexel, DFG_SAMPLES, DiffuseMode, Ibl, IblCubes, IblData, IblSettings};
use super::sh::{self, Sh9};
use super::{EnvMap, load, prefilter};
use crate::error::Result;
use crate::scene::Environment;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

impl IblData {
    /// Build from a cleaned map.
    pub fn build(env: &EnvMap, s: &IblSettings) -> Self {
        let lut = DfgLut::new(s.lut_size as usize, DFG_SAMPLES, s.geometry);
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
        // With bright lights on, the prefiltered specular is built from the map without
        // them (they are shaded as area lights); radiance (background, filtered importance
        // sampling) and irradiance keep the whole map.
        let rest = (s.bright_lights > 0).then(|| {
            let (map, _) = super::lights::extract(env, s.bright_lights);
            radiance_cube::<CubeTexel>(&map, n)
        });
        let (spec_chain, spec_src) = rest.as_ref().map_or((&chain, &radiance), |(c, r)| (c, r));
        let spec = prefilter::prefilter(
            spec_src,
            spec_chain,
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

    /// Build the IBL of an [`Environment`] whose source is a colour or map, without cache.
    pub fn uncached(env: &Environment, settings: &IblSettings) -> Result<Ibl> {
        let (map, _) = load::load_environment(env)?;
        Self::from_env_map(map, settings)
    }
}

/// The one "prepare the image light of a scene" path (CLI, viewer, bench, library API):
/// `None` when the environment gives neither light nor background
/// ([`super::needs_preparing`]: the whole image-light code path is then skipped), else the
/// prepared [`Ibl`] from the disk cache when possible, with its report. Warnings are in
/// the report for the caller to show its own way.
pub fn prepare_scene_light(
    env: &Environment,
    settings: &IblSettings,
) -> Result<Option<(Ibl, PrepareReport)>> {
    if !super::needs_preparing(env) {
        return Ok(None);
    }
    Ibl::prepare(env, settings).map(Some)
}
