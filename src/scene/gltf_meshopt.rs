//! `EXT_meshopt_compression`: buffer views stored compressed by meshoptimizer's codecs.
//!
//! Takes: a glTF document's JSON and its loaded buffers. Produces: the same buffers with
//! every compressed view decoded into the place the view itself names (its `buffer`,
//! `byteOffset`, `byteLength`) — usually a "fallback" buffer that the file declares with a
//! length but no data, which [`fallback_len`] lets the loader allocate as zeros. After this
//! the rest of the glTF loader reads accessors as if the file had never been compressed, so
//! nothing past this module knows about meshopt.
//!
//! Why built this way: decoding in place, once, before any accessor is read, keeps the
//! accessor checks and readers of `gltf.rs` unchanged (they see ordinary bytes). The codecs
//! are meshoptimizer's own C++ (the `meshopt` crate: the reference decoder, fuzzed
//! upstream, safe for untrusted input — it returns an error for malformed data and never
//! writes past the output), called through the crate's typed safe wrappers: a vertex of
//! `byteStride` bytes is decoded as `[u32; byteStride / 4]`, so strides up to 128 bytes are
//! read (gltfpack writes at most 16; the extension allows 256). A pure-Rust decoder was not
//! written: it would be ~500 lines to keep bit-exact with the reference for no gain here.
//! Modes: ATTRIBUTES, TRIANGLES, INDICES; filters: NONE, OCTAHEDRAL, QUATERNION, EXPONENTIAL
//! (applied in place after decoding, as the extension specifies).

use gltf::json::{self, Root};
use serde_json::Value;

/// The extension's name, as in `extensionsRequired`.
pub const NAME: &str = "EXT_meshopt_compression";

/// Largest `byteStride` decoded (the typed decoder's widest vertex, `[u32; 32]`).
const MAX_STRIDE: usize = 128;

/// Bound on decoded bytes per compressed byte when sizing a fallback buffer: meshopt's
/// densest case (a constant attribute, 2 header bits per 16-byte group) is about 64:1, so
/// a fallback buffer larger than this many times the file's compressed bytes (plus 1 MiB)
/// cannot be filled by its views and is refused before allocating it.
const MAX_RATIO: u64 = 256;

/// One compressed view, as the extension object describes it.
struct Compressed {
    buffer: usize,
    offset: usize,
    length: usize,
    stride: usize,
    count: usize,
    mode: Mode,
    filter: Filter,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Mode {
    Attributes,
    Triangles,
    Indices,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Filter {
    None,
    Octahedral,
    Quaternion,
    Exponential,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Attributes => "ATTRIBUTES",
            Mode::Triangles => "TRIANGLES",
            Mode::Indices => "INDICES",
        }
    }
}

impl Filter {
    fn name(self) -> &'static str {
        match self {
            Filter::None => "NONE",
            Filter::Octahedral => "OCTAHEDRAL",
            Filter::Quaternion => "QUATERNION",
            Filter::Exponential => "EXPONENTIAL",
        }
    }
}

fn ext_of(others: &serde_json::Map<String, Value>) -> Option<&Value> {
    others.get(NAME)
}

/// The byte length to allocate (as zeros) for buffer `index` if it is a meshopt fallback
/// buffer (`"EXT_meshopt_compression": {"fallback": true}`: a length, no data); `None` for
/// an ordinary buffer. Refuses a fallback larger than its compressed views could fill.
pub fn fallback_len(root: &Root, index: usize) -> Result<Option<usize>, String> {
    let Some(b) = root.buffers.get(index) else {
        return Ok(None);
    };
    let fallback = b
        .extensions
        .as_ref()
        .and_then(|e| ext_of(&e.others))
        .and_then(|v| v.get("fallback"))
        .and_then(Value::as_bool)
        .unwrap_or(false);
    if !fallback {
        return Ok(None);
    }
    let compressed: u64 = root
        .buffer_views
        .iter()
        .filter_map(|v| v.extensions.as_ref().and_then(|e| ext_of(&e.others)))
        .filter_map(|e| e.get("byteLength").and_then(Value::as_u64))
        .fold(0u64, u64::saturating_add);
    let len = b.byte_length.0;
    let cap = compressed.saturating_mul(MAX_RATIO).saturating_add(1 << 20);
    if len > cap {
        return Err(format!(
            "buffer {index}: {NAME} fallback buffer of {len} bytes is more than its {compressed} \
             compressed bytes can decode to"
        ));
    }
    usize::try_from(len)
        .map(Some)
        .map_err(|_| format!("buffer {index}: byteLength {len} too large"))
}

/// Whether any buffer view of `root` is meshopt-compressed.
pub fn used(root: &Root) -> bool {
    root.buffer_views.iter().any(|v| {
        v.extensions
            .as_ref()
            .and_then(|e| ext_of(&e.others))
            .is_some()
    })
}

fn parse(i: usize, view: &json::buffer::View) -> Result<Option<Compressed>, String> {
    let Some(ext) = view.extensions.as_ref().and_then(|e| ext_of(&e.others)) else {
        return Ok(None);
    };
    let what = format!("buffer view {i}: {NAME}");
    let num = |key: &str, required: bool| -> Result<usize, String> {
        match ext.get(key) {
            None if !required => Ok(0),
            None => Err(format!("{what}: missing {key}")),
            Some(v) => v
                .as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| format!("{what}: {key} {v} is not a non-negative integer")),
        }
    };
    let mode = match ext.get("mode").and_then(Value::as_str) {
        Some("ATTRIBUTES") => Mode::Attributes,
        Some("TRIANGLES") => Mode::Triangles,
        Some("INDICES") => Mode::Indices,
        Some(m) => return Err(format!("{what}: unknown mode '{m}'")),
        None => return Err(format!("{what}: missing mode")),
    };
    let filter = match ext.get("filter").map(|f| f.as_str()) {
        None | Some(Some("NONE")) => Filter::None,
        Some(Some("OCTAHEDRAL")) => Filter::Octahedral,
        Some(Some("QUATERNION")) => Filter::Quaternion,
        Some(Some("EXPONENTIAL")) => Filter::Exponential,
        Some(_) => return Err(format!("{what}: unknown filter {}", ext["filter"])),
    };
    let c = Compressed {
        buffer: num("buffer", true)?,
        offset: num("byteOffset", false)?,
        length: num("byteLength", true)?,
        stride: num("byteStride", true)?,
        count: num("count", true)?,
        mode,
        filter,
    };
    let stride_ok = match (mode, filter) {
        (Mode::Attributes, Filter::None | Filter::Exponential) => {
            c.stride.is_multiple_of(4) && (4..=256).contains(&c.stride)
        }
        (Mode::Attributes, Filter::Octahedral) => c.stride == 4 || c.stride == 8,
        (Mode::Attributes, Filter::Quaternion) => c.stride == 8,
        (_, Filter::None) => c.stride == 2 || c.stride == 4,
        (_, f) => {
            return Err(format!(
                "{what}: filter {} is only allowed in ATTRIBUTES mode, not {}",
                f.name(),
                mode.name()
            ));
        }
    };
    if !stride_ok {
        return Err(format!(
            "{what}: byteStride {} is not allowed for mode {} with filter {}",
            c.stride,
            mode.name(),
            filter.name()
        ));
    }
    if mode == Mode::Attributes && c.stride > MAX_STRIDE {
        return Err(format!(
            "{what}: byteStride {} is above the {MAX_STRIDE} bytes this loader decodes",
            c.stride
        ));
    }
    if mode == Mode::Triangles && !c.count.is_multiple_of(3) {
        return Err(format!(
            "{what}: TRIANGLES count {} is not a multiple of 3",
            c.count
        ));
    }
    Ok(Some(c))
}

/// Decode every compressed buffer view of `root` into `buffers` (indexed like
/// `root.buffers`). An error names the buffer view and what is wrong with it.
pub fn decode(root: &Root, buffers: &mut [gltf::buffer::Data]) -> Result<(), String> {
    for (i, view) in root.buffer_views.iter().enumerate() {
        let Some(c) = parse(i, view)? else {
            continue;
        };
        let what = format!("buffer view {i}: {NAME}");
        let size = c
            .count
            .checked_mul(c.stride)
            .ok_or_else(|| format!("{what}: count × byteStride overflows"))?;
        let target_buf = view.buffer.value();
        let target_off = view.byte_offset.map_or(0, |o| o.0 as usize);
        let target_len = view.byte_length.0 as usize;
        if size > target_len {
            return Err(format!(
                "{what}: {} × {} bytes decoded do not fit the view's byteLength {target_len}",
                c.count, c.stride
            ));
        }
        let src = buffers
            .get(c.buffer)
            .and_then(|b| b.0.get(c.offset..c.offset.checked_add(c.length)?))
            .ok_or_else(|| {
                format!(
                    "{what}: compressed bytes {}..+{} lie outside buffer {}",
                    c.offset, c.length, c.buffer
                )
            })?;
        let decoded = decode_view(src, &c).map_err(|e| {
            format!(
                "{what}: compressed data cannot be decoded ({}, {} × {} bytes): {e}",
                c.mode.name(),
                c.count,
                c.stride
            )
        })?;
        let dst = buffers
            .get_mut(target_buf)
            .and_then(|b| {
                let end = target_off.checked_add(size)?;
                b.0.get_mut(target_off..end)
            })
            .ok_or_else(|| {
                format!("{what}: the view's bytes lie outside its buffer {target_buf}")
            })?;
        dst.copy_from_slice(&decoded);
    }
    Ok(())
}

/// Decode one view's compressed bytes: `count × stride` bytes out, filter applied.
fn decode_view(src: &[u8], c: &Compressed) -> Result<Vec<u8>, String> {
    let e = |e: meshopt::Error| match e {
        // meshoptimizer's decoders return -1 for a bad header, -2 for malformed or
        // truncated data, -3 for a size that does not match.
        meshopt::Error::Native(c) => {
            format!("malformed or truncated data (meshoptimizer code {c})")
        }
        e => e.to_string(),
    };
    match (c.mode, c.stride) {
        (Mode::Triangles, 2) => {
            bytes(meshopt::decode_index_buffer::<u16>(src, c.count).map_err(e)?)
        }
        (Mode::Triangles, _) => {
            bytes(meshopt::decode_index_buffer::<u32>(src, c.count).map_err(e)?)
        }
        (Mode::Indices, 2) => {
            bytes(meshopt::decode_index_sequence::<u16>(src, c.count).map_err(e)?)
        }
        (Mode::Indices, _) => {
            bytes(meshopt::decode_index_sequence::<u32>(src, c.count).map_err(e)?)
        }
        (Mode::Attributes, stride) => {
            let mut words = attributes(src, c.count, stride / 4)?;
            filter(&mut words, c.filter, stride)?;
            bytes(words)
        }
    }
}

fn bytes<T: bytemuck::Pod>(v: Vec<T>) -> Result<Vec<u8>, String> {
    Ok(bytemuck::cast_slice(&v).to_vec())
}

/// Vertices of `n` 32-bit words each, as a flat word array (aligned for the filters).
fn attributes(src: &[u8], count: usize, n: usize) -> Result<Vec<u32>, String> {
    macro_rules! by_width {
        ($($w:literal)*) => {
            match n {
                $($w => meshopt::decode_vertex_buffer::<[u32; $w]>(src, count)
                    .map(|v| bytemuck::cast_slice::<[u32; $w], u32>(&v).to_vec()),)*
                _ => return Err(format!("byteStride {} not decoded", n * 4)),
            }
        };
    }
    by_width!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32)
        .map_err(|e| match e {
            meshopt::Error::Native(c) => {
                format!("malformed or truncated data (meshoptimizer code {c})")
            }
            e => e.to_string(),
        })
}

fn filter(words: &mut [u32], f: Filter, stride: usize) -> Result<(), String> {
    let cast = |e: bytemuck::PodCastError| format!("filter layout: {e:?}");
    match (f, stride) {
        (Filter::None, _) => {}
        (Filter::Octahedral, 4) => {
            meshopt::decode_filter_oct::<i8>(bytemuck::try_cast_slice_mut(words).map_err(cast)?)
        }
        (Filter::Octahedral, _) => {
            meshopt::decode_filter_oct::<i16>(bytemuck::try_cast_slice_mut(words).map_err(cast)?)
        }
        (Filter::Quaternion, _) => {
            meshopt::decode_filter_quat(bytemuck::try_cast_slice_mut(words).map_err(cast)?)
        }
        // Each 32-bit word is decoded in isolation, so any stride is one word per "vertex".
        (Filter::Exponential, _) => {
            meshopt::decode_filter_exp::<1>(bytemuck::try_cast_slice_mut(words).map_err(cast)?)
        }
    }
    Ok(())
}
