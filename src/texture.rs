//! Material textures: storage, mip chains and trilinear sampling, scalar and 8 lanes.
//!
//! Takes: decoded images (8-bit sRGB or linear, or linear f32) with a wrap mode per axis.
//! Produces: a [`TextureSet`] — every level of every texture in one of two pools (8-bit
//! images as packed RGBA8, 16-bit and float images as linear RGBA f32), so a lane's fetch is
//! one index into one slice — and the sampler the rasterizer, the path tracer and the tests
//! share ([`TextureSet::sample_grad`] / [`TextureSet::sample_grad8`]).
//!
//! 8-bit images stay 8-bit ([`TexelFormat::Srgb8`] / [`TexelFormat::Unorm8`]): 4 bytes a
//! texel, 5.3 with the mip chain, where linear f32 took 16 and 21.3 (a 2048² base colour map
//! 85 MiB → 21 MiB). A fetch decodes each texel *before* filtering (glTF's rule: base colour
//! and emissive are sRGB, everything else linear, and filtering happens in linear): sRGB
//! channels through a 256-entry table of the exact curve, linear ones as `byte / 255` —
//! the values the f32 pool held, so level 0 samples exactly as before. Mips are 2×2 box
//! averages of the *linear* values (odd sizes: the last row/column is folded into the one
//! before), re-encoded to the nearest 8-bit code, as GPUs build sRGB mip chains; a level
//! therefore differs from the true linear average by at most half a code.
//!
//! Sampling is trilinear: the level comes from screen-space derivatives of the texture
//! coordinates, `lod = log2 max(|∂uv/∂x|, |∂uv/∂y|)` in texels of level 0 (the isotropic
//! rule GPUs use), bilinear within each of the two nearest levels, linear between them.
//! Coordinates follow glTF: (0, 0) is the top-left of the image, texel centres at half
//! integers. The 8-lane path computes its texel indices and weights per lane with the very
//! function the scalar path uses and blends with the same fused operations, so lanes equal
//! the scalar result bit for bit; only the fetches (8 at a time, [`gather_rgba8`]) and the
//! blends are SIMD. Spans whose lanes all sit below level 0 (magnification) skip the second
//! level's four gathers.
//!
//! The 8-bit fetch gathers one 32-bit word per texel and decodes it in registers (sRGB: three
//! table reads per lane; linear: an int→float conversion and a division, bit-equal to the
//! table). The f32 pool (alpha kept for alignment of the 128-bit loads) serves 16-bit and float
//! images and the two built-in 1×1 textures (whose 0.5 is not an 8-bit value).

use crate::simd::{
    F8, I8, V3x8, f8_bits_to_i8, gather_rgba8, gather_rgba8_lut, gather_u32_8, i8_bits_to_f8,
    select, splat,
};
use glam::{Vec2, Vec3};

/// Texture inputs of a source triangle (in the rasterizer, a table parallel to its `ShadeTri`s, filled only
/// when the scene is textured, so untextured frames carry none of it).
#[derive(Clone, Copy, Debug, Default)]
pub struct TexTri {
    /// Texture coordinates (set 0) of the three vertices.
    pub uv: [glam::Vec2; 3],
    /// Texture coordinates of set 1 (zero where the mesh has none).
    pub uv1: [glam::Vec2; 3],
    /// World-space tangents (xyz, bitangent sign in w); zero where the mesh has none.
    pub t: [glam::Vec4; 3],
    /// Vertex colours (linear RGB); white where the mesh has none.
    pub color: [Vec3; 3],
}

/// Largest texture side accepted (a 16384² RGBA f32 texture is 4 GiB before mips).
pub const MAX_TEXTURE_DIM: u32 = 8192;

/// What happens outside [0, 1] along one axis (glTF sampler wrap modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wrap {
    #[default]
    Repeat,
    Clamp,
    Mirror,
}

/// How 8-bit texels encode values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorSpace {
    /// sRGB transfer function (base colour, emissive).
    Srgb,
    /// Stored as is (metallic-roughness, normal, occlusion).
    Linear,
}

/// How a texture's texels are stored, and so how a fetch decodes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelFormat {
    /// Packed RGBA8 in [`TextureSet::texels8`]; R, G, B sRGB-encoded, A linear.
    Srgb8,
    /// Packed RGBA8 in [`TextureSet::texels8`]; every channel linear (`byte / 255`).
    Unorm8,
    /// Linear RGBA f32 in [`TextureSet::texels`].
    Float,
}

/// 8-bit decode table: `[0, 256)` the sRGB curve of `i / 255`, `[256, 512)` `i / 255`.
fn decode_lut() -> &'static [f32; 512] {
    static LUT: std::sync::OnceLock<[f32; 512]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| {
        std::array::from_fn(|i| {
            let c = (i % 256) as f32 / 255.0;
            if i < 256 { srgb_to_linear(c) } else { c }
        })
    })
}

/// The sRGB half of [`decode_lut`].
#[inline(always)]
fn srgb_lut() -> &'static [f32; 256] {
    decode_lut()[..256].try_into().expect("256 entries")
}

/// Where a format's colour channels start in [`decode_lut`].
#[inline(always)]
fn lut_base(format: TexelFormat) -> usize {
    if format == TexelFormat::Srgb8 { 0 } else { 256 }
}

/// Decode a packed RGBA8 word (R in the low byte) with the table at `base`; alpha is linear.
#[inline(always)]
fn unpack8(v: u32, base: usize) -> [f32; 4] {
    let l = decode_lut();
    let b = |s: u32| ((v >> s) & 0xff) as usize;
    [
        l[base + b(0)],
        l[base + b(8)],
        l[base + b(16)],
        l[256 + b(24)],
    ]
}

/// Linear value → the nearest sRGB 8-bit code (nearest in linear terms, through a 64 Ki
/// table on the value quantised to 16 bits; a slot is 1.5e-5 wide, a twentieth of the
/// narrowest code's).
fn encode_srgb8(x: f32) -> u8 {
    static ENC: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let t = ENC.get_or_init(|| {
        let l = decode_lut();
        let mut k = 0usize;
        (0..65536u32)
            .map(|s| {
                let x = s as f32 / 65535.0;
                while k < 255 && (l[k + 1] - x).abs() <= (l[k] - x).abs() {
                    k += 1;
                }
                k as u8
            })
            .collect()
    });
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    t[(x * 65535.0 + 0.5) as usize]
}

/// Linear value in [0, 1] → the nearest `byte / 255`.
fn encode_unorm8(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    (x * 255.0 + 0.5) as u8
}

/// One mip level's place in the pool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MipLevel {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
}

/// A texture: its levels (0 = full size) and wrap modes.
#[derive(Clone, Debug, PartialEq)]
pub struct TexInfo {
    pub name: String,
    /// Level offsets index the pool of `format`.
    pub levels: Vec<MipLevel>,
    pub wrap: [Wrap; 2],
    pub format: TexelFormat,
}

impl TexInfo {
    pub fn width(&self) -> u32 {
        self.levels[0].width
    }
    pub fn height(&self) -> u32 {
        self.levels[0].height
    }
}

/// Every texture of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureSet {
    /// All levels of the [`TexelFormat::Float`] textures, linear RGBA.
    pub texels: Vec<[f32; 4]>,
    /// All levels of the 8-bit textures, packed RGBA8 (R in the low byte).
    pub texels8: Vec<u32>,
    pub textures: Vec<TexInfo>,
}

impl Default for TextureSet {
    fn default() -> Self {
        Self::new()
    }
}

/// The uv transform of glTF's `KHR_texture_transform`: uv' = offset + R(rotation)·S(scale)·uv,
/// with the rotation turning uvs counter-clockwise in the (u, v) plane as the extension
/// defines it (u' = cos·sx·u + sin·sy·v + ox, v' = −sin·sx·u + cos·sy·v + oy; its example —
/// offset (0, 1), rotation π/2, scale ½ — maps the unit square onto the image's lower-left
/// quadrant).
pub fn khr_uv_transform(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> glam::Affine2 {
    let (s, c) = rotation.sin_cos();
    glam::Affine2::from_cols(
        Vec2::new(c * scale[0], -s * scale[0]),
        Vec2::new(s * scale[1], c * scale[1]),
        Vec2::from_array(offset),
    )
}

/// sRGB → linear (the exact piecewise curve).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl TextureSet {
    /// A 1×1 white texture: what a material slot without a texture samples (factor × 1).
    pub const WHITE: u32 = 0;
    /// A 1×1 (0.5, 0.5, 1) normal map: decodes to (0, 0, 1), the unperturbed normal.
    pub const FLAT_NORMAL: u32 = 1;

    /// A set holding only [`Self::WHITE`] and [`Self::FLAT_NORMAL`].
    pub fn new() -> Self {
        let mut s = Self {
            texels: Vec::new(),
            texels8: Vec::new(),
            textures: Vec::new(),
        };
        s.add_linear("white", 1, 1, vec![[1.0; 4]], [Wrap::Repeat; 2]);
        s.add_linear(
            "flat normal",
            1,
            1,
            vec![[0.5, 0.5, 1.0, 1.0]],
            [Wrap::Repeat; 2],
        );
        s
    }

    /// True when the set holds only the two built-in 1×1 textures.
    pub fn is_builtin_only(&self) -> bool {
        self.textures.len() <= 2
    }

    /// Add a texture from 8-bit RGBA rows (top row first); returns its index.
    pub fn add_rgba8(
        &mut self,
        name: &str,
        width: u32,
        height: u32,
        rgba: &[u8],
        space: ColorSpace,
        wrap: [Wrap; 2],
    ) -> u32 {
        assert!(width >= 1 && height >= 1 && rgba.len() == 4 * (width * height) as usize);
        use rayon::prelude::*;
        let format = match space {
            ColorSpace::Srgb => TexelFormat::Srgb8,
            ColorSpace::Linear => TexelFormat::Unorm8,
        };
        let dims = mip_dims(width, height);
        let total: usize = dims.iter().map(|&(w, h)| (w * h) as usize).sum();
        self.texels8.reserve(total);
        let base = self.texels8.len();
        self.texels8.par_extend(
            rgba.par_chunks_exact(4)
                .map(|p| u32::from_le_bytes([p[0], p[1], p[2], p[3]])),
        );
        let mut levels = vec![MipLevel {
            offset: base as u32,
            width,
            height,
        }];
        for &(w, h) in &dims[1..] {
            let prev = *levels.last().unwrap();
            let offset = self.texels8.len();
            let src = &self.texels8[prev.offset as usize..offset];
            let next = downsample8(src, prev.width, prev.height, w, h, format);
            self.texels8.extend_from_slice(&next);
            levels.push(MipLevel {
                offset: offset as u32,
                width: w,
                height: h,
            });
        }
        self.textures.push(TexInfo {
            name: name.to_string(),
            levels,
            wrap,
            format,
        });
        (self.textures.len() - 1) as u32
    }

    /// Add a texture from 8-bit rows of 1 (grey), 2 (grey, alpha), 3 (RGB) or 4 (RGBA)
    /// channels; returns its index. Grey fills R, G and B; a missing alpha is 255.
    #[allow(clippy::too_many_arguments)]
    pub fn add_u8(
        &mut self,
        name: &str,
        width: u32,
        height: u32,
        pixels: &[u8],
        channels: usize,
        space: ColorSpace,
        wrap: [Wrap; 2],
    ) -> u32 {
        use rayon::prelude::*;
        assert!((1..=4).contains(&channels));
        assert_eq!(pixels.len(), channels * (width * height) as usize);
        if channels == 4 {
            return self.add_rgba8(name, width, height, pixels, space, wrap);
        }
        let rgba: Vec<u8> = pixels
            .par_chunks_exact(channels)
            .flat_map_iter(|p| match *p {
                [g] => [g, g, g, 255],
                [g, a] => [g, g, g, a],
                [r, g, b] => [r, g, b, 255],
                _ => unreachable!("1 to 3 channels here"),
            })
            .collect();
        self.add_rgba8(name, width, height, &rgba, space, wrap)
    }

    /// Bytes the texel pools hold (every level of every texture).
    pub fn resident_bytes(&self) -> usize {
        self.texels.len() * 16 + self.texels8.len() * 4
    }

    /// Texel `i` of a texture of `format` (an absolute pool index), decoded to linear RGBA.
    #[inline(always)]
    pub fn texel(&self, format: TexelFormat, i: u32) -> [f32; 4] {
        match format {
            TexelFormat::Float => self.texels[i as usize],
            f => unpack8(self.texels8[i as usize], lut_base(f)),
        }
    }

    /// Level `level` of texture `tex`, decoded to linear RGBA (top row first): what a fetch
    /// reads, for uploads to a GPU.
    pub fn level_texels(&self, tex: u32, level: usize) -> Vec<[f32; 4]> {
        let info = &self.textures[tex as usize];
        let l = info.levels[level];
        let n = l.width * l.height;
        (l.offset..l.offset + n)
            .map(|i| self.texel(info.format, i))
            .collect()
    }

    /// Decode an image (PNG, JPEG, Radiance HDR) already in memory and add it; `path` names
    /// it in errors. 8-bit images are decoded per `space`; 16-bit and float images are taken
    /// as linear values (and refused when they hold NaN or negative texels).
    pub fn add_encoded(
        &mut self,
        bytes: &[u8],
        path: &std::path::Path,
        space: ColorSpace,
        wrap: [Wrap; 2],
    ) -> crate::error::Result<u32> {
        use crate::error::Error;
        let bad = |e: image::ImageError| Error::file(path, format!("cannot decode texture: {e}"));
        let reader = || {
            image::ImageReader::new(std::io::Cursor::new(bytes))
                .with_guessed_format()
                .map_err(|e| Error::file(path, format!("cannot read texture: {e}")))
        };
        // The header's size first: an absurd image is refused before it is decoded.
        let (w, h) = reader()?.into_dimensions().map_err(bad)?;
        if w == 0 || h == 0 || w > MAX_TEXTURE_DIM || h > MAX_TEXTURE_DIM {
            return Err(Error::file(
                path,
                format!("texture is {w}x{h}: sides must be 1..={MAX_TEXTURE_DIM}"),
            ));
        }
        let img = reader()?.decode().map_err(bad)?;
        let name = path.display().to_string();
        Ok(match img {
            image::DynamicImage::ImageRgb32F(_) | image::DynamicImage::ImageRgba32F(_) => {
                let f = img.into_rgba32f();
                let texels: Vec<[f32; 4]> = f.pixels().map(|p| p.0).collect();
                if texels.iter().flatten().any(|v| !v.is_finite() || *v < 0.0) {
                    return Err(Error::file(
                        path,
                        "texture holds NaN, Inf or negative texels",
                    ));
                }
                self.add_linear(&name, w, h, texels, wrap)
            }
            _ => {
                let rgba = img.into_rgba8();
                self.add_rgba8(&name, w, h, rgba.as_raw(), space, wrap)
            }
        })
    }

    /// Read an image file (see [`Self::add_encoded`]) and add it.
    pub fn add_file(
        &mut self,
        path: &std::path::Path,
        space: ColorSpace,
        wrap: [Wrap; 2],
    ) -> crate::error::Result<u32> {
        let bytes = crate::assets::read(path)?;
        self.add_encoded(&bytes, path, space, wrap)
    }

    /// Add a texture of linear texels (top row first) and build its mip chain; returns its
    /// index. `texels.len()` must be `width · height` (both ≥ 1).
    pub fn add_linear(
        &mut self,
        name: &str,
        width: u32,
        height: u32,
        texels: Vec<[f32; 4]>,
        wrap: [Wrap; 2],
    ) -> u32 {
        assert!(width >= 1 && height >= 1 && texels.len() == (width * height) as usize);
        let dims = mip_dims(width, height);
        // The whole chain at once: no reallocation (a 4096² map's level 0 alone is 256 MiB),
        // each level computed from the previous one in place.
        let total: usize = dims.iter().map(|&(w, h)| (w * h) as usize).sum();
        self.texels.reserve(total);
        let mut levels = Vec::with_capacity(dims.len());
        for (i, &(w, h)) in dims.iter().enumerate() {
            let offset = self.texels.len();
            levels.push(MipLevel {
                offset: offset as u32,
                width: w,
                height: h,
            });
            if i == 0 {
                self.texels.extend_from_slice(&texels);
            } else {
                let prev: MipLevel = levels[i - 1];
                let src = &self.texels[prev.offset as usize..offset];
                let next = downsample(src, prev.width, prev.height, w, h);
                self.texels.extend_from_slice(&next);
            }
        }
        self.textures.push(TexInfo {
            name: name.to_string(),
            levels,
            wrap,
            format: TexelFormat::Float,
        });
        (self.textures.len() - 1) as u32
    }

    /// Trilinear sample of texture `tex` at `uv` with screen-space derivatives `dx`, `dy`
    /// (pass zeros for level 0, bilinear). Returns linear RGB.
    pub fn sample_grad(&self, tex: u32, uv: Vec2, dx: Vec2, dy: Vec2) -> Vec3 {
        let info = &self.textures[tex as usize];
        let t = taps(info, uv, dx, dy);
        let fetch = |i: u32| Vec3::from_slice(&self.texel(info.format, i)[..3]);
        let lerp = |a: Vec3, b: Vec3, t: f32| {
            Vec3::new(
                (b.x - a.x).mul_add(t, a.x),
                (b.y - a.y).mul_add(t, a.y),
                (b.z - a.z).mul_add(t, a.z),
            )
        };
        let level = |k: usize| {
            let [i00, i10, i01, i11] = t.idx[k];
            let top = lerp(fetch(i00), fetch(i10), t.fx[k]);
            let bot = lerp(fetch(i01), fetch(i11), t.fx[k]);
            lerp(top, bot, t.fy[k])
        };
        let c0 = level(0);
        if t.t == 0.0 {
            return c0;
        }
        lerp(c0, level(1), t.t)
    }

    /// The alpha channel of [`Self::sample_grad`]'s trilinear sample (the same taps and
    /// weights, 4th channel).
    pub fn sample_alpha_grad(&self, tex: u32, uv: Vec2, dx: Vec2, dy: Vec2) -> f32 {
        let info = &self.textures[tex as usize];
        let t = taps(info, uv, dx, dy);
        let fetch = |i: u32| self.texel(info.format, i)[3];
        let lerp = |a: f32, b: f32, t: f32| (b - a).mul_add(t, a);
        let level = |k: usize| {
            let [i00, i10, i01, i11] = t.idx[k];
            let top = lerp(fetch(i00), fetch(i10), t.fx[k]);
            let bot = lerp(fetch(i01), fetch(i11), t.fx[k]);
            lerp(top, bot, t.fy[k])
        };
        let a0 = level(0);
        if t.t == 0.0 {
            return a0;
        }
        lerp(a0, level(1), t.t)
    }

    /// 8-lane twin of [`Self::sample_grad`]: lane i samples texture `tex[i]` at
    /// (u, v)\[i\] with derivatives (dudx, dvdx), (dudy, dvdy). Equal to the scalar path lane
    /// for lane (the same f32 operations in the same order).
    #[allow(clippy::too_many_arguments)]
    pub fn sample_grad8(
        &self,
        tex: [u32; 8],
        u: F8,
        v: F8,
        dudx: F8,
        dvdx: F8,
        dudy: F8,
        dvdy: F8,
    ) -> V3x8 {
        if tex.iter().all(|&t| t == tex[0]) {
            let f = self.footprint8(tex[0], u, v, [dudx, dvdx, dudy, dvdy]);
            return self.fetch8(tex[0], &f);
        }
        // Lanes read different textures, perhaps of different formats (a span across a
        // material edge, rare): the scalar sampler per lane, which the 8-lane one equals.
        let (u, v) = (u.to_array(), v.to_array());
        let d = [dudx, dvdx, dudy, dvdy].map(F8::to_array);
        V3x8::from_lanes(std::array::from_fn(|i| {
            self.sample_grad(
                tex[i],
                Vec2::new(u[i], v[i]),
                Vec2::new(d[0][i], d[1][i]),
                Vec2::new(d[2][i], d[3][i]),
            )
        }))
    }

    /// Where 8 lanes that all read texture `tex` fetch from it: texel positions within the
    /// levels and the weights. It serves every texture of the same size and wrap modes
    /// ([`Self::fits`]): a material's maps usually share one layout, so the shader computes
    /// this once per span, not once per map.
    pub fn footprint8(&self, tex: u32, u: F8, v: F8, d: [F8; 4]) -> Footprint8 {
        let info = &self.textures[tex as usize];
        Footprint8 {
            width: info.width(),
            height: info.height(),
            wrap: info.wrap,
            taps: taps8(info, u, v, d),
        }
    }

    /// True when `footprint` (made for another texture) is valid for texture `tex`.
    pub fn fits(&self, tex: u32, footprint: &Footprint8) -> bool {
        let info = &self.textures[tex as usize];
        info.width() == footprint.width
            && info.height() == footprint.height
            && info.wrap == footprint.wrap
    }

    /// Sample texture `tex` at a footprint that [`Self::fits`] it.
    pub fn fetch8(&self, tex: u32, footprint: &Footprint8) -> V3x8 {
        assert!(
            self.fits(tex, footprint),
            "footprint of another texture layout"
        );
        let info = &self.textures[tex as usize];
        let f = &footprint.taps;
        let mut t = Taps8 {
            idx: f.idx,
            fx: f.fx,
            fy: f.fy,
            t: f.t,
            level: f.level,
        };
        for k in 0..2 {
            let off = f.level[k].map(|l| info.levels[l as usize].offset);
            for c in 0..4 {
                t.idx[k][c] = std::array::from_fn(|i| f.idx[k][c][i] + off[i]);
            }
        }
        self.blend8(info.format, &t)
    }

    /// Gather 8 texels of `format` (absolute indices) as linear R, G, B lanes.
    #[inline(always)]
    fn gather8(&self, format: TexelFormat, idx: [u32; 8]) -> V3x8 {
        if format == TexelFormat::Float {
            let [r, g, b] = gather_rgba8(&self.texels, idx);
            return V3x8::new(r, g, b);
        }
        if format == TexelFormat::Unorm8 {
            let v = gather_u32_8(&self.texels8, idx);
            let byte = |s: i32| (v >> s) & I8::splat(0xff);
            // The same correctly rounded division as the table's `i / 255`.
            let ch = |s: i32| F8::from_i32x8(byte(s)) / splat(255.0);
            return V3x8::new(ch(0), ch(8), ch(16));
        }
        let [r, g, b] = gather_rgba8_lut(&self.texels8, idx, srgb_lut());
        V3x8::new(r, g, b)
    }

    /// Gather and blend the taps (absolute indices into the pool of `format`).
    #[inline(always)]
    fn blend8(&self, format: TexelFormat, t: &Taps8) -> V3x8 {
        let level = |k: usize| {
            let g = |c: usize| self.gather8(format, t.idx[k][c]);
            let top = lerp8(g(0), g(1), t.fx[k]);
            let bot = lerp8(g(2), g(3), t.fx[k]);
            lerp8(top, bot, t.fy[k])
        };
        let c0 = level(0);
        if t.t.simd_eq(F8::ZERO).all() {
            return c0;
        }
        lerp8(c0, level(1), t.t)
    }
}

/// See [`TextureSet::footprint8`].
pub struct Footprint8 {
    width: u32,
    height: u32,
    wrap: [Wrap; 2],
    /// Indices relative to each lane's level.
    taps: Taps8,
}

#[inline(always)]
fn lerp8(a: V3x8, b: V3x8, t: F8) -> V3x8 {
    V3x8::new(
        (b.x - a.x).mul_add(t, a.x),
        (b.y - a.y).mul_add(t, a.y),
        (b.z - a.z).mul_add(t, a.z),
    )
}

/// Where one trilinear sample reads: four texel indices (x0y0, x1y0, x0y1, x1y1) and the
/// bilinear weights of each of two levels, and the weight `t` of the second level.
#[derive(Clone, Copy, Debug, Default)]
struct Taps {
    idx: [[u32; 4]; 2],
    fx: [f32; 2],
    fy: [f32; 2],
    t: f32,
}

/// [`Taps`] of 8 lanes.
#[derive(Clone, Copy)]
struct Taps8 {
    idx: [[[u32; 8]; 4]; 2],
    fx: [F8; 2],
    fy: [F8; 2],
    t: F8,
    /// Level per lane (for [`taps8`]'s level-relative indices).
    level: [[u8; 8]; 2],
}

/// log2 to ~2e-5 absolute (exponent + an atanh series on the mantissa), the same f32
/// operations as [`log2_approx8`]. A level of detail needs no more: GPUs keep 8 fractional
/// bits. Zero and denormals give about −127, +∞ and NaN about +128 (both then clamp to a
/// level).
#[inline]
pub fn log2_approx(x: f32) -> f32 {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let p = s2.mul_add(s2.mul_add(s2.mul_add(1.0 / 7.0, 1.0 / 5.0), 1.0 / 3.0), 1.0);
    (s * p).mul_add(2.0 * std::f32::consts::LOG2_E, e as f32)
}

/// 8-lane twin of [`log2_approx`].
#[inline(always)]
pub fn log2_approx8(x: F8) -> F8 {
    let bits = f8_bits_to_i8(x);
    let e = F8::from_i32x8(((bits >> 23) & I8::splat(0xff)) - I8::splat(127));
    let m = i8_bits_to_f8((bits & I8::splat(0x007f_ffff)) | I8::splat(0x3f80_0000));
    let s = (m - F8::ONE) / (m + F8::ONE);
    let s2 = s * s;
    let p = s2.mul_add(
        s2.mul_add(
            s2.mul_add(splat(1.0 / 7.0), splat(1.0 / 5.0)),
            splat(1.0 / 3.0),
        ),
        F8::ONE,
    );
    (s * p).mul_add(splat(2.0 * std::f32::consts::LOG2_E), e)
}

/// `a > b ? a : b`, spelled out so NaN behaves the same in the scalar and 8-lane paths.
#[inline(always)]
fn pick_max(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// Level of detail for derivatives in uv units, on a `w`×`h` level 0:
/// ½ log2 max(|dx·size|², |dy·size|²) (NaN derivatives count as 0).
pub fn lod(w: u32, h: u32, dx: Vec2, dy: Vec2) -> f32 {
    let (sw, sh) = (w as f32, h as f32);
    let (ax, ay) = (dx.x * sw, dx.y * sh);
    let (bx, by) = (dy.x * sw, dy.y * sh);
    let rho2 = pick_max(ax.mul_add(ax, ay * ay), bx.mul_add(bx, by * by));
    let rho2 = if rho2.is_nan() { 0.0 } else { rho2 };
    0.5 * log2_approx(rho2)
}

/// Reduce a coordinate to one period of its wrap mode (so that f32 texel coordinates stay
/// small): [0, 1] for repeat, [0, 2] for mirror, [−1, 2] for clamp. Non-finite → 0.
#[inline(always)]
fn reduce(c: f32, wrap: Wrap) -> f32 {
    let c = if c.is_finite() { c } else { 0.0 };
    match wrap {
        Wrap::Repeat => c - c.floor(),
        Wrap::Mirror => c - 2.0 * (c * 0.5).floor(),
        Wrap::Clamp => c.clamp(-1.0, 2.0),
    }
}

/// An integer-valued texel coordinate of a reduced coordinate ([`reduce`]) into [0, n).
#[inline(always)]
fn wrap_reduced(i: f32, n: f32, wrap: Wrap) -> f32 {
    match wrap {
        Wrap::Repeat => {
            if i < 0.0 {
                i + n
            } else if i >= n {
                i - n
            } else {
                i
            }
        }
        Wrap::Clamp => i.clamp(0.0, n - 1.0),
        Wrap::Mirror => {
            let i = if i < 0.0 { -1.0 - i } else { i };
            let i = if i >= 2.0 * n { i - 2.0 * n } else { i };
            if i >= n { 2.0 * n - 1.0 - i } else { i }
        }
    }
}

/// 8-lane [`reduce`].
#[inline(always)]
fn reduce8(c: F8, wrap: Wrap) -> F8 {
    let c = select(c.is_finite(), c, F8::ZERO);
    match wrap {
        Wrap::Repeat => c - c.floor(),
        Wrap::Mirror => c - splat(2.0) * (c * splat(0.5)).floor(),
        Wrap::Clamp => c.max(splat(-1.0)).min(splat(2.0)),
    }
}

/// 8-lane [`wrap_reduced`].
#[inline(always)]
fn wrap_reduced8(i: F8, n: F8, wrap: Wrap) -> F8 {
    match wrap {
        Wrap::Repeat => {
            let i = select(i.simd_lt(F8::ZERO), i + n, i);
            select(i.simd_ge(n), i - n, i)
        }
        Wrap::Clamp => i.max(F8::ZERO).min(n - F8::ONE),
        Wrap::Mirror => {
            let i = select(i.simd_lt(F8::ZERO), -F8::ONE - i, i);
            let n2 = n + n;
            let i = select(i.simd_ge(n2), i - n2, i);
            select(i.simd_ge(n), n2 - F8::ONE - i, i)
        }
    }
}

/// The chosen levels and the weight between them.
#[inline(always)]
fn levels_of(lod: f32, n: usize) -> (usize, usize, f32) {
    let top = (n - 1) as f32;
    let l = lod.max(0.0).min(top);
    let l0 = l.floor();
    let (i0, i1) = (l0 as usize, (l0 as usize + 1).min(n - 1));
    (i0, i1, if i1 == i0 { 0.0 } else { l - l0 })
}

fn taps(info: &TexInfo, uv: Vec2, dx: Vec2, dy: Vec2) -> Taps {
    let n = info.levels.len();
    let (l0, l1, t) = levels_of(lod(info.width(), info.height(), dx, dy), n);
    let mut out = Taps {
        t,
        ..Default::default()
    };
    let (u, v) = (reduce(uv.x, info.wrap[0]), reduce(uv.y, info.wrap[1]));
    for (k, li) in [l0, l1].into_iter().enumerate() {
        let lv = info.levels[li];
        let (x0, x1, fx) = axis(u, lv.width, info.wrap[0]);
        let (y0, y1, fy) = axis(v, lv.height, info.wrap[1]);
        let at = |x: u32, y: u32| lv.offset + y * lv.width + x;
        out.idx[k] = [at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1)];
        out.fx[k] = fx;
        out.fy[k] = fy;
    }
    out
}

/// The two texels along one axis of size `n` around reduced coordinate `c` and the weight
/// of the second. Texel i covers [i, i + 1) in texel space, centre i + ½.
#[inline(always)]
fn axis(c: f32, n: u32, wrap: Wrap) -> (u32, u32, f32) {
    let nf = n as f32;
    let x = c.mul_add(nf, -0.5);
    let x0 = x.floor();
    let i0 = wrap_reduced(x0, nf, wrap);
    let i1 = wrap_reduced(x0 + 1.0, nf, wrap);
    (i0 as u32, i1 as u32, x - x0)
}

/// 8-lane [`taps`] for lanes that all read one texture (the common case: a span inside one
/// material); the level may differ per lane. Indices are relative to each lane's level
/// (`level`); [`TextureSet::fetch8`] adds the level offsets of the texture it reads.
#[inline(always)]
fn taps8(info: &TexInfo, u: F8, v: F8, d: [F8; 4]) -> Taps8 {
    let n = info.levels.len();
    let (sw, sh) = (splat(info.width() as f32), splat(info.height() as f32));
    let (ax, ay) = (d[0] * sw, d[1] * sh);
    let (bx, by) = (d[2] * sw, d[3] * sh);
    let (ra, rb) = (ax.mul_add(ax, ay * ay), bx.mul_add(bx, by * by));
    let rho2 = select(ra.simd_gt(rb), ra, rb);
    let rho2 = select(rho2.is_nan(), F8::ZERO, rho2);
    let lod = splat(0.5) * log2_approx8(rho2);
    let top = splat((n - 1) as f32);
    let l = lod.max(F8::ZERO).min(top);
    let l0 = l.floor();
    let l0i = l0.to_array().map(|x| x as usize);
    let l1i = l0i.map(|x| (x + 1).min(n - 1));
    let t = select(l0.simd_ge(top), F8::ZERO, l - l0);
    let (u, v) = (reduce8(u, info.wrap[0]), reduce8(v, info.wrap[1]));
    let mut out = Taps8 {
        idx: [[[0; 8]; 4]; 2],
        fx: [F8::ZERO; 2],
        fy: [F8::ZERO; 2],
        t,
        level: [l0i.map(|l| l as u8), l1i.map(|l| l as u8)],
    };
    for (k, li) in [l0i, l1i].into_iter().enumerate() {
        let lv = li.map(|i| info.levels[i]);
        let w = F8::from(lv.map(|l| l.width as f32));
        let h = F8::from(lv.map(|l| l.height as f32));
        let axis8 = |c: F8, n: F8, wrap: Wrap| {
            let x = c.mul_add(n, splat(-0.5));
            let x0 = x.floor();
            let i0 = wrap_reduced8(x0, n, wrap).trunc_int();
            let i1 = wrap_reduced8(x0 + F8::ONE, n, wrap).trunc_int();
            (i0, i1, x - x0)
        };
        let (x0, x1, fx) = axis8(u, w, info.wrap[0]);
        let (y0, y1, fy) = axis8(v, h, info.wrap[1]);
        let wi = I8::from(lv.map(|l| l.width as i32));
        let (r0, r1) = (y0 * wi, y1 * wi);
        let idx = |v: I8| v.to_array().map(|i| i as u32);
        out.idx[k] = [idx(r0 + x0), idx(r0 + x1), idx(r1 + x0), idx(r1 + x1)];
        out.fx[k] = fx;
        out.fy[k] = fy;
    }
    out
}

/// Map an integer texel coordinate into [0, n).
pub fn wrap_index(i: i64, n: u32, wrap: Wrap) -> u32 {
    let n = n as i64;
    (match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::Clamp => i.clamp(0, n - 1),
        Wrap::Mirror => {
            let m = i.rem_euclid(2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
    }) as u32
}

/// The sizes of a `width`×`height` texture's mip chain, level 0 first, down to 1×1.
fn mip_dims(width: u32, height: u32) -> Vec<(u32, u32)> {
    let mut dims = vec![(width, height)];
    while let Some(&(w, h)) = dims.last().filter(|&&(w, h)| w > 1 || h > 1) {
        dims.push(((w / 2).max(1), (h / 2).max(1)));
    }
    dims
}

/// [`downsample_with`] of packed RGBA8 texels of `format`: decoded to linear, averaged,
/// re-encoded to the nearest code.
fn downsample8(src: &[u32], w: u32, h: u32, nw: u32, nh: u32, format: TexelFormat) -> Vec<u32> {
    let base = lut_base(format);
    let enc = |x: f32| match format {
        TexelFormat::Srgb8 => encode_srgb8(x),
        _ => encode_unorm8(x),
    };
    downsample_with(
        src,
        (w, h, nw, nh),
        |t| unpack8(t, base),
        |m| u32::from_le_bytes([enc(m[0]), enc(m[1]), enc(m[2]), encode_unorm8(m[3])]),
    )
}

/// 2×2 box filter of linear f32 texels from `w`×`h` to `nw`×`nh`.
fn downsample(src: &[[f32; 4]], w: u32, h: u32, nw: u32, nh: u32) -> Vec<[f32; 4]> {
    downsample_with(src, (w, h, nw, nh), |t| t, |m| m)
}

/// 2×2 box filter from `w`×`h` to `nw`×`nh` (each side halved, or 1 kept at 1) of texels
/// stored as `T`: `decode` gives a texel's linear RGBA, `encode` stores a mean. An odd
/// side's last source texel goes into the last destination texel, so every source texel
/// is counted and the average of the image is kept. Sums in f64.
fn downsample_with<T: Copy + Default + Send + Sync>(
    src: &[T],
    (w, h, nw, nh): (u32, u32, u32, u32),
    decode: impl Fn(T) -> [f32; 4] + Sync,
    encode: impl Fn([f32; 4]) -> T + Sync,
) -> Vec<T> {
    let span = |i: u32, n: u32, nn: u32| {
        let lo = i * n / nn;
        let hi = if i + 1 == nn { n } else { (i + 1) * n / nn };
        lo..hi
    };
    use rayon::prelude::*;
    let mut out = vec![T::default(); (nw * nh) as usize];
    out.par_chunks_mut(nw as usize)
        .enumerate()
        .for_each(|(y, row)| {
            let ys = span(y as u32, h, nh);
            for (x, o) in row.iter_mut().enumerate() {
                let xs = span(x as u32, w, nw);
                let mut acc = [0.0f64; 4];
                let mut count = 0.0;
                for sy in ys.clone() {
                    for sx in xs.clone() {
                        let t = decode(src[(sy * w + sx) as usize]);
                        for c in 0..4 {
                            acc[c] += t[c] as f64;
                        }
                        count += 1.0;
                    }
                }
                *o = encode(acc.map(|a| (a / count) as f32));
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_modes() {
        let r: Vec<u32> = (-3..6).map(|i| wrap_index(i, 3, Wrap::Repeat)).collect();
        assert_eq!(r, [0, 1, 2, 0, 1, 2, 0, 1, 2]);
        let c: Vec<u32> = (-3..6).map(|i| wrap_index(i, 3, Wrap::Clamp)).collect();
        assert_eq!(c, [0, 0, 0, 0, 1, 2, 2, 2, 2]);
        let m: Vec<u32> = (-3..6).map(|i| wrap_index(i, 3, Wrap::Mirror)).collect();
        assert_eq!(m, [2, 1, 0, 0, 1, 2, 2, 1, 0]);
    }

    #[test]
    fn mips_keep_the_average() {
        let mut s = TextureSet::new();
        let odd = s.add_linear("odd", 5, 3, vec![[1.0; 4]; 15], [Wrap::Repeat; 2]);
        let info = &s.textures[odd as usize];
        let dims: Vec<(u32, u32)> = info.levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(dims, [(5, 3), (2, 1), (1, 1)]);
        // Power-of-two sides: every level keeps the mean exactly (up to f32 rounding).
        let (w, h) = (8u32, 4u32);
        let tex: Vec<[f32; 4]> = (0..w * h).map(|i| [i as f32, 1.0, 0.0, 1.0]).collect();
        let mean = tex.iter().map(|t| t[0] as f64).sum::<f64>() / (w * h) as f64;
        let id = s.add_linear("t", w, h, tex, [Wrap::Repeat; 2]);
        let info = &s.textures[id as usize];
        assert_eq!(info.levels.len(), 4);
        let last = info.levels.last().unwrap();
        assert!((s.texels[last.offset as usize][0] as f64 - mean).abs() < 1e-5);
    }
}
