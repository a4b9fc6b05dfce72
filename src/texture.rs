//! Material textures: storage, mip chains and trilinear sampling, scalar and 8 lanes.
//!
//! Takes: decoded images (8-bit sRGB or linear, or linear f32) with a wrap mode per axis.
//! Produces: a [`TextureSet`] — every level of every texture in one pool of linear RGBA f32
//! texels, so a lane's fetch is one index into one slice whatever texture it reads — and the
//! sampler the rasterizer, the path tracer and the tests share ([`TextureSet::sample_grad`] /
//! [`TextureSet::sample_grad8`]).
//!
//! Colour textures are decoded from sRGB to linear *before* filtering and mip generation
//! (glTF's rule: base colour and emissive are sRGB, everything else linear), so a mip level
//! is the true average of the linear texels under it. Mips are 2×2 box averages down to 1×1
//! (odd sizes: the last row/column is folded into the one before).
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
//! Storage is RGBA f32, 16 bytes a texel (alpha kept for alignment of the 128-bit loads, not
//! read): a 2048² texture with its mips takes 85 MiB. Half floats would halve that at the
//! cost of a conversion per fetch; not done.

use crate::simd::{F8, V3x8, gather_rgba8};
use glam::{Vec2, Vec3};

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

/// One mip level's place in the pool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Level {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
}

/// A texture: its levels (0 = full size) and wrap modes.
#[derive(Clone, Debug, PartialEq)]
pub struct TexInfo {
    pub name: String,
    pub levels: Vec<Level>,
    pub wrap: [Wrap; 2],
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
    /// All levels of all textures, linear RGBA.
    pub texels: Vec<[f32; 4]>,
    pub textures: Vec<TexInfo>,
}

impl Default for TextureSet {
    fn default() -> Self {
        Self::new()
    }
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
        let lut: Vec<f32> = (0..256)
            .map(|i| {
                let c = i as f32 / 255.0;
                match space {
                    ColorSpace::Srgb => srgb_to_linear(c),
                    ColorSpace::Linear => c,
                }
            })
            .collect();
        let texels = rgba
            .chunks_exact(4)
            .map(|p| {
                [
                    lut[p[0] as usize],
                    lut[p[1] as usize],
                    lut[p[2] as usize],
                    p[3] as f32 / 255.0,
                ]
            })
            .collect();
        self.add_linear(name, width, height, texels, wrap)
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
        let img = image::load_from_memory(bytes)
            .map_err(|e| Error::file(path, format!("cannot decode texture: {e}")))?;
        let (w, h) = (img.width(), img.height());
        if w == 0 || h == 0 || w > MAX_TEXTURE_DIM || h > MAX_TEXTURE_DIM {
            return Err(Error::file(
                path,
                format!("texture is {w}x{h}: sides must be 1..={MAX_TEXTURE_DIM}"),
            ));
        }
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
        let mut levels = Vec::new();
        let (mut w, mut h) = (width, height);
        let mut cur = texels;
        loop {
            levels.push(Level {
                offset: self.texels.len() as u32,
                width: w,
                height: h,
            });
            self.texels.extend_from_slice(&cur);
            if w == 1 && h == 1 {
                break;
            }
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            cur = downsample(&cur, w, h, nw, nh);
            (w, h) = (nw, nh);
        }
        self.textures.push(TexInfo {
            name: name.to_string(),
            levels,
            wrap,
        });
        (self.textures.len() - 1) as u32
    }

    /// Trilinear sample of texture `tex` at `uv` with screen-space derivatives `dx`, `dy`
    /// (pass zeros for level 0, bilinear). Returns linear RGB.
    pub fn sample_grad(&self, tex: u32, uv: Vec2, dx: Vec2, dy: Vec2) -> Vec3 {
        let t = taps(&self.textures[tex as usize], uv, dx, dy);
        let fetch = |i: u32| Vec3::from_slice(&self.texels[i as usize][..3]);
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

    /// 8-lane twin of [`Self::sample_grad`]: lane i samples texture `tex[i]` at
    /// (u, v)[i] with derivatives (dudx, dvdx), (dudy, dvdy). Equal to the scalar path lane
    /// for lane.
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
        let (u, v) = (u.to_array(), v.to_array());
        let (ux, vx, uy, vy) = (
            dudx.to_array(),
            dvdx.to_array(),
            dudy.to_array(),
            dvdy.to_array(),
        );
        let lanes: [Taps; 8] = std::array::from_fn(|i| {
            taps(
                &self.textures[tex[i] as usize],
                Vec2::new(u[i], v[i]),
                Vec2::new(ux[i], vx[i]),
                Vec2::new(uy[i], vy[i]),
            )
        });
        let level = |k: usize| {
            let g = |c: usize| {
                let [r, g, b] = gather_rgba8(&self.texels, lanes.map(|t| t.idx[k][c]));
                V3x8::new(r, g, b)
            };
            let fx = F8::from(lanes.map(|t| t.fx[k]));
            let fy = F8::from(lanes.map(|t| t.fy[k]));
            let top = lerp8(g(0), g(1), fx);
            let bot = lerp8(g(2), g(3), fx);
            lerp8(top, bot, fy)
        };
        let c0 = level(0);
        if lanes.iter().all(|t| t.t == 0.0) {
            return c0;
        }
        lerp8(c0, level(1), F8::from(lanes.map(|t| t.t)))
    }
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

/// Level of detail for derivatives in uv units, on a `w`×`h` level 0.
pub fn lod(w: u32, h: u32, dx: Vec2, dy: Vec2) -> f32 {
    let s = Vec2::new(w as f32, h as f32);
    let rho2 = (dx * s).length_squared().max((dy * s).length_squared());
    // log2(ρ) = ½ log2(ρ²); ρ² = 0 gives −∞: level 0.
    0.5 * rho2.log2()
}

fn taps(info: &TexInfo, uv: Vec2, dx: Vec2, dy: Vec2) -> Taps {
    let n = info.levels.len();
    let mut l = lod(info.width(), info.height(), dx, dy);
    if !l.is_finite() {
        // NaN derivatives read level 0; +∞ the coarsest.
        l = if l == f32::INFINITY {
            (n - 1) as f32
        } else {
            0.0
        };
    }
    let l = l.clamp(0.0, (n - 1) as f32);
    let l0 = l.floor();
    let t = l - l0;
    let l0 = l0 as usize;
    let l1 = (l0 + 1).min(n - 1);
    let mut out = Taps {
        t: if l1 == l0 { 0.0 } else { t },
        ..Default::default()
    };
    let (u, v) = (
        if uv.x.is_finite() { uv.x } else { 0.0 },
        if uv.y.is_finite() { uv.y } else { 0.0 },
    );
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

/// The two texels along one axis of size `n` around coordinate `c` (uv units) and the
/// weight of the second.
fn axis(c: f32, n: u32, wrap: Wrap) -> (u32, u32, f32) {
    // Texel space: texel i covers [i, i + 1), centre i + ½. f64 keeps the integer part exact
    // for coordinates far outside [0, 1].
    let x = c as f64 * n as f64 - 0.5;
    let x0 = x.floor();
    let f = (x - x0) as f32;
    let i0 = x0.clamp(-(1i64 << 40) as f64, (1i64 << 40) as f64) as i64;
    (wrap_index(i0, n, wrap), wrap_index(i0 + 1, n, wrap), f)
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

/// 2×2 box filter from `w`×`h` to `nw`×`nh` (each side halved, or 1 kept at 1). An odd
/// side's last source texel goes into the last destination texel, so every source texel
/// is counted and the average of the image is kept.
fn downsample(src: &[[f32; 4]], w: u32, h: u32, nw: u32, nh: u32) -> Vec<[f32; 4]> {
    let span = |i: u32, n: u32, nn: u32| {
        let lo = i * n / nn;
        let hi = if i + 1 == nn { n } else { (i + 1) * n / nn };
        lo..hi
    };
    let mut out = Vec::with_capacity((nw * nh) as usize);
    for y in 0..nh {
        let ys = span(y, h, nh);
        for x in 0..nw {
            let xs = span(x, w, nw);
            let mut acc = [0.0f64; 4];
            let mut count = 0.0;
            for sy in ys.clone() {
                for sx in xs.clone() {
                    let t = src[(sy * w + sx) as usize];
                    for c in 0..4 {
                        acc[c] += t[c] as f64;
                    }
                    count += 1.0;
                }
            }
            out.push(acc.map(|a| (a / count) as f32));
        }
    }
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
