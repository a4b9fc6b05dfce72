//! The on-disk cache of prepared image lighting.
//!
//! Takes: the map file's bytes, the [`Environment`] (intensity, rotation) and the
//! [`IblSettings`]; an [`IblData`] to store. Produces: `<dir>/<key>.ibl` files, and
//! [`IblData`] read back bit-identical.
//!
//! Key: 64-bit FNV-1a over a format tag, the file content (word-wise, [`Fnv::write_bulk`]),
//! intensity and rotation (bits),
//! every setting (the DFG table's geometry term included) and the texel format. FNV-1a is written out here, so keys are stable across
//! Rust versions and platforms (std's `DefaultHasher` is not specified to be); it is not
//! collision-resistant against an adversary, which a local cache does not need.
//!
//! Directory: `$SPECULA_CACHE_DIR` if set (the value `off` disables the cache), else
//! `$XDG_CACHE_HOME/specula`, else `$HOME/.cache/specula`, else `<temp>/specula-cache`.
//!
//! Format (little endian): `b"SPECIBL\0"`, version u32, key u64, then the radiance cube, the
//! specular cube, an irradiance flag and cube (each: level count u32, (size u32, offset u32)
//! per level, texel count u64, words per texel u32, the words), SH9 (27 f32), the DFG table
//! (size u32, 2·size² f32), and a checksum u64 of everything before it ([`Fnv::write_bulk`]). A file that
//! is short, has a bad checksum, another version or key, or a layout that does not match
//! the settings is ignored (with a warning) and rebuilt, never a panic. Files are written
//! to a temporary name and renamed, so a crash mid-write leaves no half file under the key.

use super::cubemap::{CubeLevel, CubeMips, Texel};
use super::dfg::DfgLut;
use super::ibl::{CubeTexel, DiffuseMode, IblCubes, IblData, IblSettings};
use super::sh::Sh9;
use crate::scene::{Environment, Geometry};
use glam::Vec3;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"SPECIBL\0";
/// Bump when the content of the prepared data changes meaning. 2: the specular levels
/// are the exact sum over a radiance mip, not filtered importance sampling, and the
/// irradiance cube is summed in f32 lanes (`prefilter.rs`). 3: the map's bytes in the key
/// and the file's checksum go through [`Fnv::write_bulk`]. 4: the radiance cube's texels
/// are converted 8 lanes at a time (`EnvMap::radiance8`; within 2e-4 of version 3's).
pub const VERSION: u32 = 4;

/// Whether a prepare used the cache.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CacheStatus {
    /// Read from the cache.
    Hit,
    /// Built (and written if the directory was writable).
    Miss,
    /// No cache involved (uniform environment, or the cache disabled).
    NotUsed,
}

/// 64-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn u32(&mut self, v: u32) {
        self.write(&v.to_le_bytes());
    }
    /// Absorb a large byte string fast: four interleaved lanes over 8-byte words, each step
    /// `x = (h ^ w)·K, h = x ^ (x >> 29)` with K the odd 64-bit golden-ratio constant (both
    /// parts bijections of `h` for a given word, so any change to one word changes that
    /// lane), the tail bytes and the lanes then folded in byte by byte. The xor-shift is
    /// there because a multiply alone leaves a difference in the top bit in the top bit:
    /// the first version (`rotl((h ^ w)·P, 23)` with FNV's sparse prime) gave equal sums for
    /// flips of bit 40 of one word and bit 63 of the next (the test below found them).
    /// ~1 cycle per 8 bytes against byte-wise FNV-1a's ~4 per byte: the 4.5 MB cache file's
    /// checksum went from ~5 ms to well under 1 ms of a warm CLI run.
    pub fn write_bulk(&mut self, bytes: &[u8]) {
        const P: u64 = 0x0000_0100_0000_01b3;
        const K: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut lanes = [self.0, !self.0, self.0 ^ P, self.0.rotate_left(32)];
        let mut chunks = bytes.chunks_exact(32);
        for c in &mut chunks {
            for (k, h) in lanes.iter_mut().enumerate() {
                let w = u64::from_le_bytes(c[k * 8..k * 8 + 8].try_into().expect("8 bytes"));
                let x = (*h ^ w).wrapping_mul(K);
                *h = x ^ (x >> 29);
            }
        }
        self.write(chunks.remainder());
        for h in lanes {
            self.write(&h.to_le_bytes());
        }
        self.write(&(bytes.len() as u64).to_le_bytes());
    }
}

/// The cache directory (see the module doc); `None` if disabled.
pub fn default_dir() -> Option<PathBuf> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
    if let Some(d) = var("SPECULA_CACHE_DIR") {
        return (d != "off").then(|| PathBuf::from(d));
    }
    if let Some(x) = var("XDG_CACHE_HOME") {
        return Some(PathBuf::from(x).join("specula"));
    }
    if let Some(h) = var("HOME") {
        return Some(PathBuf::from(h).join(".cache").join("specula"));
    }
    Some(std::env::temp_dir().join("specula-cache"))
}

/// The cache key of a map file's content under an environment's intensity and rotation and
/// the settings.
pub fn key(bytes: &[u8], env: &Environment, s: &IblSettings) -> u64 {
    let mut h = Fnv::default();
    h.write(MAGIC);
    h.u32(VERSION);
    h.write(CubeTexel::NAME.as_bytes());
    h.write(&(bytes.len() as u64).to_le_bytes());
    h.write_bulk(bytes);
    h.u32(env.intensity.to_bits());
    h.u32(env.rotation_y.to_bits());
    for v in [
        s.face_size,
        s.specular_mips,
        s.prefilter_samples,
        s.irradiance_face_size,
        s.lut_size,
    ] {
        h.u32(v);
    }
    h.u32(matches!(s.diffuse, DiffuseMode::Cubemap) as u32);
    h.u32(s.multiscatter as u32);
    h.u32(super::ibl::DFG_SAMPLES);
    // The DFG table's geometry term. Hashed only when it is not the default, so the keys
    // (and the files already cached) of the default settings are what they were before
    // the choice existed.
    if s.geometry != Geometry::SchlickGgx {
        h.write(b"geometry");
        h.write(s.geometry.name().as_bytes());
    }
    // The specular cube is built from the map without its bright lights: hashed only when
    // on, so the default keys stay what they were.
    if s.bright_lights != 0 {
        h.write(b"bright_lights");
        h.u32(s.bright_lights);
    }
    h.0
}

pub fn file_path(dir: &Path, key: u64) -> PathBuf {
    dir.join(format!("{key:016x}.ibl"))
}

// ---------------------------------------------------------------------------------------
// writing

fn put_cube<T: Texel>(out: &mut Vec<u8>, c: &CubeMips<T>) {
    out.extend((c.levels.len() as u32).to_le_bytes());
    for l in &c.levels {
        out.extend(l.size.to_le_bytes());
        out.extend(l.offset.to_le_bytes());
    }
    out.extend((c.texels.len() as u64).to_le_bytes());
    out.extend((T::WORDS as u32).to_le_bytes());
    out.reserve(c.texels.len() * T::WORDS * 4);
    for t in &c.texels {
        for w in &t.words()[..T::WORDS] {
            out.extend(w.to_le_bytes());
        }
    }
}

/// Serialise (the file's bytes).
pub fn encode(key: u64, d: &IblData) -> Option<Vec<u8>> {
    let cubes = d.cubes.as_ref()?;
    let mut out = Vec::new();
    out.extend(MAGIC);
    out.extend(VERSION.to_le_bytes());
    out.extend(key.to_le_bytes());
    put_cube(&mut out, &cubes.radiance);
    put_cube(&mut out, &cubes.specular);
    out.extend((cubes.irradiance.is_some() as u32).to_le_bytes());
    if let Some(irr) = &cubes.irradiance {
        put_cube(&mut out, irr);
    }
    for c in &d.sh.c {
        for x in c.to_array() {
            out.extend(x.to_le_bytes());
        }
    }
    out.extend((d.lut.size as u32).to_le_bytes());
    for ab in &d.lut.ab {
        out.extend(ab[0].to_le_bytes());
        out.extend(ab[1].to_le_bytes());
    }
    let mut h = Fnv::default();
    h.write_bulk(&out);
    out.extend(h.0.to_le_bytes());
    Some(out)
}

/// Write atomically (temporary file + rename). Errors are warnings for the report.
pub fn write(path: &Path, key: u64, d: &IblData) -> Result<(), String> {
    let bytes =
        encode(key, d).ok_or_else(|| "nothing to cache for a uniform environment".to_string())?;
    let fail = |e: std::io::Error| format!("{}: cannot write IBL cache: {e}", path.display());
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(fail)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, &bytes).map_err(fail)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e)
    })
}

// ---------------------------------------------------------------------------------------
// reading

struct Reader<'a> {
    b: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.b.len() {
            return None;
        }
        let (h, t) = self.b.split_at(n);
        self.b = t;
        Some(h)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
    fn f32(&mut self) -> Option<f32> {
        self.u32().map(f32::from_bits)
    }
    fn cube<T: Texel>(&mut self) -> Option<CubeMips<T>> {
        let count = self.u32()? as usize;
        if count == 0 || count > 32 {
            return None;
        }
        let mut levels = Vec::with_capacity(count);
        for _ in 0..count {
            levels.push(CubeLevel {
                size: self.u32()?,
                offset: self.u32()?,
            });
        }
        let n = self.u64()? as usize;
        if self.u32()? as usize != T::WORDS || n.checked_mul(T::WORDS * 4)? > self.b.len() {
            return None;
        }
        let raw = self.take(n * T::WORDS * 4)?;
        // One fixed array per texel, no allocation: a `Vec` per texel made reading a 4.5 MB
        // file cost ~6 ms of a warm CLI run.
        let texels = raw
            .chunks_exact(T::WORDS * 4)
            .map(|c| {
                let mut w = [0u32; 4];
                for (k, b) in c.chunks_exact(4).enumerate() {
                    w[k] = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
                T::from_words(&w[..T::WORDS])
            })
            .collect();
        CubeMips::try_from_parts(levels, texels)
    }
}

/// Parse a cache file's bytes; `None` if anything does not match.
pub fn decode(bytes: &[u8], key: u64, s: &IblSettings) -> Option<IblData> {
    if bytes.len() < 8 + 4 + 8 + 8 {
        return None;
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    let mut h = Fnv::default();
    h.write_bulk(body);
    if h.0.to_le_bytes() != sum {
        return None;
    }
    let mut r = Reader { b: body };
    if r.take(8)? != MAGIC || r.u32()? != VERSION || r.u64()? != key {
        return None;
    }
    let radiance: CubeMips<CubeTexel> = r.cube()?;
    let specular: CubeMips<CubeTexel> = r.cube()?;
    let irradiance = match r.u32()? {
        0 => None,
        1 => Some(r.cube::<CubeTexel>()?),
        _ => return None,
    };
    let mut c = [Vec3::ZERO; 9];
    for v in &mut c {
        *v = Vec3::new(r.f32()?, r.f32()?, r.f32()?);
    }
    let size = r.u32()? as usize;
    if size != s.lut_size as usize {
        return None;
    }
    let mut ab = Vec::with_capacity(size * size);
    for _ in 0..size * size {
        ab.push([r.f32()?, r.f32()?]);
    }
    let layout_ok = radiance.levels[0].size == s.face_size
        && specular.level_count() == s.specular_mips as usize
        && irradiance.is_some() == (s.diffuse == DiffuseMode::Cubemap)
        && irradiance
            .as_ref()
            .is_none_or(|i| i.levels[0].size == s.irradiance_face_size)
        && r.b.is_empty();
    layout_ok.then_some(IblData {
        cubes: Some(IblCubes {
            radiance,
            specular,
            irradiance,
        }),
        sh: Sh9 { c },
        lut: DfgLut { size, ab },
    })
}

/// Read a cache file: `Ok(None)` if absent, `Err(warning)` if present but unusable.
pub fn read(path: &Path, key: u64, s: &IblSettings) -> Result<Option<IblData>, String> {
    match std::fs::read(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!(
            "{}: cannot read IBL cache ({e}); rebuilding",
            path.display()
        )),
        Ok(bytes) => decode(&bytes, key, s).map(Some).ok_or_else(|| {
            format!(
                "{}: corrupt or outdated IBL cache file ignored; rebuilding",
                path.display()
            )
        }),
    }
}
