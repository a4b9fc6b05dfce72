//! Basis Universal transcoding to 8-bit texels: ETC1S (the BasisLZ payload of a KTX2 file,
//! `supercompressionScheme` 1) by our own transcoder, and UASTC LDR 4×4 (uncompressed or
//! Zstandard) through the `basisu` crate ([`decode_uastc`], at the end of the file).
//!
//! Takes: the KTX2 supercompression global data (endpoint and selector codebooks, the
//! slice Huffman tables, one image descriptor per image), level 0's bytes, the image size
//! and how many slices the data format descriptor names (1: RGB or grey; 2: RGB + alpha).
//! Produces: RGB8 texels (one slice) or RGBA8 (two: the second slice's green is alpha),
//! rows top to bottom as stored.
//!
//! Written from the specifications, not from basisu's sources: KTX 2.0 appendices "BasisLZ
//! Global Data" and "BasisLZ/ETC1S Bitstream Specification" (KhronosGroup/KTX-Specification,
//! read 2026-12-18) for the codebooks, the Deflate-style canonical Huffman tables (RFC 1951
//! section 3.2.2) and the slice's endpoint / selector index decoding; the Khronos Data
//! Format Specification 1.4 sections ETC1 and ETC1S (KhronosGroup/DataFormat `etc1.txt`)
//! for the block decode: ETC1S is ETC1 in differential mode with zero colour deltas, one
//! intensity table for both subblocks, so a block is one 5-bit-per-channel base colour
//! (expanded to 8 bits by repeating its top 3 bits), one of the 8 intensity modifier
//! tables and 16 two-bit selectors.
//!
//! Why our own ETC1S: when it was written the one crates.io binding (`basis-universal`
//! 0.3.1) had no KTX2 transcoder; the `basisu` crate added later for UASTC decodes ETC1S
//! to the same texels but slower (docs/textures-compressed.md). Both checked against
//! basisu 1.16.3's own decoding of the same files, texel for texel (tests/texture_formats.rs).
//!
//! Speed: about 20 ms per 2048² texture on one core (docs/textures-compressed.md: Huffman
//! decoding through one lookup table per code, a 4-colour palette per block).
//!
//! Bad data (a section past the end, a bad Huffman table, an index past its codebook, a
//! bitstream that runs out) is an `Err` with one line; nothing here panics on input.

/// Bits read least significant first, as BasisLZ writes them. Reads past the end give
/// zeros and mark the reader overrun, which [`Bits::check`] turns into an error.
struct Bits<'a> {
    data: &'a [u8],
    /// Next byte to load into `buf`.
    next: usize,
    buf: u64,
    /// Valid bits in `buf`.
    have: u32,
    /// Bits consumed past the end of `data`.
    over: u32,
}

impl<'a> Bits<'a> {
    fn new(data: &'a [u8]) -> Self {
        Bits {
            data,
            next: 0,
            buf: 0,
            have: 0,
            over: 0,
        }
    }

    fn refill(&mut self) {
        while self.have <= 56 {
            let b = self.data.get(self.next).copied().unwrap_or(0);
            self.next += 1;
            self.buf |= (b as u64) << self.have;
            self.have += 8;
        }
    }

    /// The next `n` (≤ 32) bits without consuming them.
    fn peek(&mut self, n: u32) -> u32 {
        if self.have < n {
            self.refill();
        }
        (self.buf & ((1u64 << n) - 1)) as u32
    }

    fn skip(&mut self, n: u32) {
        self.buf >>= n;
        self.have -= n;
        let consumed = (self.next * 8) as u64 - self.have as u64;
        let len = (self.data.len() * 8) as u64;
        if consumed > len {
            self.over = (consumed - len) as u32;
        }
    }

    fn get(&mut self, n: u32) -> u32 {
        let v = self.peek(n);
        self.skip(n);
        v
    }

    /// `Err` when more bits were read than the data holds.
    fn check(&self, what: &str) -> Result<(), String> {
        if self.over > 0 {
            Err(format!("{what} is truncated"))
        } else {
            Ok(())
        }
    }
}

/// A canonical Huffman decoding table: `table[reversed code bits]` = symbol << 5 | length
/// (0 = no code), indexed by the next `bits` bits of the stream (codes are sent most
/// significant bit first, as in Deflate, into a stream read least significant first).
struct Huffman {
    table: Vec<u32>,
    bits: u32,
}

impl Huffman {
    /// Deflate's canonical code assignment (RFC 1951 3.2.2) from code lengths (0 = unused,
    /// at most 16). Over-subscribed lengths are an error; an incomplete code is allowed
    /// (its unused bit patterns are an error when met).
    fn new(lengths: &[u8]) -> Result<Self, String> {
        let mut count = [0u32; 17];
        for &l in lengths {
            count[l as usize] += 1;
        }
        count[0] = 0;
        let mut left: i64 = 1;
        for c in &count[1..] {
            left = left * 2 - *c as i64;
            if left < 0 {
                return Err("a Huffman table's code lengths are over-subscribed".into());
            }
        }
        let bits = (1..=16u32)
            .rev()
            .find(|&l| count[l as usize] > 0)
            .unwrap_or(1);
        let mut next = [0u32; 17];
        let mut code = 0u32;
        for l in 1..=16 {
            code = (code + count[l - 1]) << 1;
            next[l] = code;
        }
        let mut table = vec![0u32; 1 << bits];
        for (sym, &l) in lengths.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let l = l as u32;
            let c = next[l as usize];
            next[l as usize] += 1;
            let rev = c.reverse_bits() >> (32 - l);
            let mut i = rev as usize;
            while i < table.len() {
                table[i] = (sym as u32) << 5 | l;
                i += 1 << l;
            }
        }
        Ok(Huffman { table, bits })
    }

    fn decode(&self, b: &mut Bits) -> Result<u32, String> {
        let e = self.table[b.peek(self.bits) as usize];
        if e == 0 {
            return Err("a Huffman code is not in its table".into());
        }
        b.skip(e & 31);
        Ok(e >> 5)
    }
}

/// The order code-length code lengths are sent in (KTX 2.0 BasisLZ spec).
const CODE_LENGTH_ORDER: [usize; 21] = [
    17, 18, 19, 20, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15, 16,
];

/// `read_huffman_table()` of the BasisLZ spec: the symbol count, the code-length code,
/// then the RLE-coded code lengths.
fn read_huffman(b: &mut Bits) -> Result<Huffman, String> {
    let total = b.get(14) as usize;
    let n = b.get(5) as usize;
    if n == 0 || n > 21 {
        return Err(format!(
            "a Huffman table has {n} code-length codes (1..=21 allowed)"
        ));
    }
    let mut cl = [0u8; 21];
    for &o in &CODE_LENGTH_ORDER[..n] {
        cl[o] = b.get(3) as u8;
    }
    let cl = Huffman::new(&cl)?;
    let mut lengths = vec![0u8; total];
    let mut i = 0;
    while i < total {
        let s = cl.decode(b)?;
        b.check("a Huffman table")?;
        let (run, value) = match s {
            0..=16 => (1, s as u8),
            17 => (b.get(3) as usize + 3, 0),
            18 => (b.get(7) as usize + 11, 0),
            19 | 20 => {
                let prev = if i > 0 { lengths[i - 1] } else { 0 };
                if prev == 0 {
                    return Err("a Huffman table repeats a zero or missing code length".into());
                }
                let run = if s == 19 {
                    b.get(2) as usize + 3
                } else {
                    b.get(7) as usize + 7
                };
                (run, prev)
            }
            _ => return Err(format!("a Huffman table has code-length symbol {s}")),
        };
        if i + run > total {
            return Err(format!(
                "a Huffman table's code lengths run past its {total} symbols"
            ));
        }
        lengths[i..i + run].fill(value);
        i += run;
    }
    b.check("a Huffman table")?;
    Huffman::new(&lengths)
}

/// An ETC1S endpoint: 5-bit base colour and intensity table index.
#[derive(Clone, Copy, Default)]
struct Endpoint {
    rgb: [u8; 3],
    inten: u8,
}

fn read_endpoints(data: &[u8], count: usize) -> Result<Vec<Endpoint>, String> {
    let b = &mut Bits::new(data);
    let models = [read_huffman(b)?, read_huffman(b)?, read_huffman(b)?];
    let inten_model = read_huffman(b)?;
    let grey = b.get(1) == 1;
    b.check("the endpoint codebook")?;
    let model_of = |v: u8| match v {
        0..=9 => &models[0],
        10..=21 => &models[1],
        _ => &models[2],
    };
    let mut prev = Endpoint {
        rgb: [16; 3],
        inten: 0,
    };
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        let d = inten_model.decode(b)?;
        prev.inten = ((prev.inten as u32 + d) & 7) as u8;
        let channels = if grey { 1 } else { 3 };
        for c in 0..channels {
            let d = model_of(prev.rgb[c]).decode(b)?;
            prev.rgb[c] = ((prev.rgb[c] as u32 + d) & 31) as u8;
        }
        if grey {
            prev.rgb = [prev.rgb[0]; 3];
        }
        out.push(prev);
    }
    b.check("the endpoint codebook")?;
    Ok(out)
}

/// Selector codebook entries: four rows, each four 2-bit selectors from the low bits up.
fn read_selectors(data: &[u8], count: usize) -> Result<Vec<[u8; 4]>, String> {
    let b = &mut Bits::new(data);
    if b.get(2) != 0 {
        return Err("the selector codebook's two reserved bits are not zero".into());
    }
    let raw = b.get(1) == 1;
    let mut out: Vec<[u8; 4]> = Vec::with_capacity(count);
    if raw {
        for _ in 0..count {
            out.push(std::array::from_fn(|_| b.get(8) as u8));
        }
    } else {
        let delta = read_huffman(b)?;
        if count > 0 {
            out.push(std::array::from_fn(|_| b.get(8) as u8));
        }
        for i in 1..count {
            let mut s = out[i - 1];
            for v in &mut s {
                let d = delta.decode(b)?;
                if d > 255 {
                    return Err(format!("a selector delta is {d} (a byte was expected)"));
                }
                *v ^= d as u8;
            }
            out.push(s);
        }
    }
    b.check("the selector codebook")?;
    Ok(out)
}

/// The slice Huffman tables and the selector history buffer size.
struct Tables {
    endpoint_pred: Huffman,
    endpoint_delta: Huffman,
    selector: Huffman,
    selector_rle: Huffman,
    history: usize,
}

fn read_tables(data: &[u8]) -> Result<Tables, String> {
    let b = &mut Bits::new(data);
    let t = Tables {
        endpoint_pred: read_huffman(b)?,
        endpoint_delta: read_huffman(b)?,
        selector: read_huffman(b)?,
        selector_rle: read_huffman(b)?,
        history: b.get(13) as usize,
    };
    b.check("the slice Huffman tables")?;
    Ok(t)
}

/// The decoded global data: codebooks, tables and the image descriptors.
pub struct Global {
    endpoints: Vec<Endpoint>,
    selectors: Vec<[u8; 4]>,
    tables: Tables,
    /// Per image: flags, RGB slice (offset, length), alpha slice (offset, length).
    images: Vec<(u32, [(usize, usize); 2])>,
}

fn u32_at(d: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([d[o], d[o + 1], d[o + 2], d[o + 3]])
}

/// Parse the BasisLZ global data of a file with `image_count` images (all levels, layers,
/// faces and depth slices).
pub fn read_global(d: &[u8], image_count: usize) -> Result<Global, String> {
    let head = 20usize;
    if d.len() < head {
        return Err(format!(
            "BasisLZ global data is {} bytes, its header needs 20",
            d.len()
        ));
    }
    let endpoint_count = u16::from_le_bytes([d[0], d[1]]) as usize;
    let selector_count = u16::from_le_bytes([d[2], d[3]]) as usize;
    let lens = [u32_at(d, 4), u32_at(d, 8), u32_at(d, 12), u32_at(d, 16)].map(|v| v as usize);
    let need = lens
        .iter()
        .fold(head as u64 + 20 * image_count as u64, |a, &l| a + l as u64);
    if need != d.len() as u64 {
        return Err(format!(
            "BasisLZ global data is {} bytes, its header and {image_count} image descriptors say {need}",
            d.len()
        ));
    }
    if endpoint_count == 0 || selector_count == 0 {
        return Err(format!(
            "BasisLZ global data has {endpoint_count} endpoints and {selector_count} selectors (at least 1 each needed)"
        ));
    }
    let images = (0..image_count)
        .map(|i| {
            let o = head + 20 * i;
            let v: [usize; 5] = std::array::from_fn(|k| u32_at(d, o + 4 * k) as usize);
            (v[0] as u32, [(v[1], v[2]), (v[3], v[4])])
        })
        .collect();
    let mut o = head + 20 * image_count;
    let mut section = |l: usize| {
        let s = &d[o..o + l];
        o += l;
        s
    };
    let (e, s, t) = (section(lens[0]), section(lens[1]), section(lens[2]));
    let endpoints = read_endpoints(e, endpoint_count)?;
    let selectors = read_selectors(s, selector_count)?;
    let tables = read_tables(t)?;
    Ok(Global {
        endpoints,
        selectors,
        tables,
        images,
    })
}

/// The approximate move-to-front list of recently used selector indices.
struct History {
    values: Vec<u32>,
    rover: usize,
}

impl History {
    fn add(&mut self, v: u32) {
        self.values[self.rover] = v;
        self.rover += 1;
        if self.rover == self.values.len() {
            self.rover = self.values.len() / 2;
        }
    }

    fn use_index(&mut self, i: usize) {
        if i > 0 {
            self.values.swap(i / 2, i);
        }
    }
}

/// Endpoint prediction symbols: 4 blocks x 2 bits, plus one "repeat the last symbol".
const PRED_REPEAT: u32 = 256;
/// A run of repeated prediction symbols is at least this long.
const PRED_MIN_REPEAT: u32 = 3;
/// Selector RLE: run sizes at least 3; the last RLE symbol (63) means a VLC-coded size.
const RLE_MIN: u32 = 3;
const RLE_LONG: u32 = 63;

/// Variable-length integer: chunks of `bits` bits whose top bit says another follows.
fn vlc(b: &mut Bits, bits: u32) -> u32 {
    let data = bits - 1;
    let (mut v, mut shift) = (0u32, 0u32);
    loop {
        let s = b.get(bits);
        v |= (s & ((1 << data) - 1)) << shift;
        shift += data;
        if s >> data == 0 || shift >= 32 {
            return v;
        }
    }
}

/// One slice's endpoint and selector indices, block by block in memory order.
fn slice_indices(g: &Global, data: &[u8], bw: usize, bh: usize) -> Result<Vec<(u16, u16)>, String> {
    let t = &g.tables;
    let (ne, ns) = (g.endpoints.len() as u32, g.selectors.len() as u32);
    let b = &mut Bits::new(data);
    let mut out = Vec::with_capacity(bw * bh);
    let mut preds = [vec![0u16; bw], vec![0u16; bw]];
    let mut pred_bits = vec![0u8; bw.div_ceil(2)];
    let mut history = History {
        values: vec![0; t.history],
        rover: t.history / 2,
    };
    let rle_symbol = ns + t.history as u32;
    let (mut rle_left, mut cur_bits, mut prev_sym, mut repeat, mut prev_e) =
        (0u32, 0u32, 0u32, 0u32, 0u32);
    for by in 0..bh {
        let row = by & 1;
        for bx in 0..bw {
            if bx & 1 == 0 {
                if row == 0 {
                    if repeat > 0 {
                        repeat -= 1;
                        cur_bits = prev_sym;
                    } else {
                        let s = t.endpoint_pred.decode(b)?;
                        if s == PRED_REPEAT {
                            repeat = vlc(b, 5) + PRED_MIN_REPEAT - 1;
                            cur_bits = prev_sym;
                        } else if s > PRED_REPEAT {
                            return Err(format!("an endpoint prediction symbol is {s}"));
                        } else {
                            cur_bits = s;
                            prev_sym = s;
                        }
                    }
                    pred_bits[bx >> 1] = (cur_bits >> 4) as u8;
                } else {
                    cur_bits = pred_bits[bx >> 1] as u32;
                }
            }
            let pred = cur_bits & 3;
            cur_bits >>= 2;
            let e = match pred {
                0 => prev_e,
                1 => preds[row ^ 1][bx] as u32,
                2 => {
                    if bx == 0 {
                        return Err(
                            "a block at the left edge predicts its endpoint from the upper left"
                                .into(),
                        );
                    }
                    preds[row ^ 1][bx - 1] as u32
                }
                _ => {
                    let mut e = t.endpoint_delta.decode(b)? + prev_e;
                    if e >= ne {
                        e -= ne;
                    }
                    e
                }
            };
            if e >= ne {
                return Err(format!(
                    "a block's endpoint index {e} is past the codebook's {ne}"
                ));
            }
            preds[row][bx] = e as u16;
            prev_e = e;
            let sym = if rle_left > 0 {
                rle_left -= 1;
                ns
            } else {
                let s = t.selector.decode(b)?;
                if s == rle_symbol {
                    let r = t.selector_rle.decode(b)?;
                    rle_left = if r == RLE_LONG {
                        vlc(b, 8) + RLE_MIN
                    } else {
                        r + RLE_MIN
                    };
                    rle_left -= 1;
                    ns
                } else {
                    s
                }
            };
            let s = if sym >= ns {
                let h = (sym - ns) as usize;
                if h >= history.values.len() {
                    return Err(format!(
                        "a block's selector history index {h} is past the history's {}",
                        history.values.len()
                    ));
                }
                let s = history.values[h];
                history.use_index(h);
                s
            } else {
                if !history.values.is_empty() {
                    history.add(sym);
                }
                sym
            };
            if s >= ns {
                return Err(format!(
                    "a block's selector index {s} is past the codebook's {ns}"
                ));
            }
            out.push((e as u16, s as u16));
        }
        b.check("an ETC1S slice")?;
    }
    Ok(out)
}

/// ETC1 intensity modifier tables (KDFS "Intensity modifier sets for ETC1"): the small and
/// the large modifier of each table codeword.
const INTENSITY: [[i32; 2]; 8] = [
    [2, 8],
    [5, 17],
    [9, 29],
    [13, 42],
    [18, 60],
    [24, 80],
    [33, 106],
    [47, 183],
];

/// The four colours of an ETC1S endpoint, by selector value 0..=3 (-b, -a, +a, +b).
fn palette(e: Endpoint) -> [[u8; 3]; 4] {
    let [a, b] = INTENSITY[e.inten as usize];
    let base = e.rgb.map(|c| ((c << 3) | (c >> 2)) as i32);
    [-b, -a, a, b].map(|m| base.map(|c| (c + m).clamp(0, 255) as u8))
}

/// Decode one slice into `out` (`stride` bytes per texel, written from byte `channel`
/// on: 3 channels for colour, 1 for alpha taken from the green channel).
fn decode_slice(
    g: &Global,
    data: &[u8],
    (w, h): (usize, usize),
    out: &mut [u8],
    stride: usize,
    alpha: bool,
) -> Result<(), String> {
    let (bw, bh) = (w.div_ceil(4), h.div_ceil(4));
    let idx = slice_indices(g, data, bw, bh)?;
    for (i, &(e, s)) in idx.iter().enumerate() {
        let (bx, by) = (i % bw * 4, i / bw * 4);
        let pal = palette(g.endpoints[e as usize]);
        let sel = g.selectors[s as usize];
        for (y, &row) in sel.iter().enumerate().take(h - by.min(h)) {
            let ty = by + y;
            for x in 0..4.min(w - bx) {
                let c = pal[(row >> (2 * x) & 3) as usize];
                let o = (ty * w + bx + x) * stride;
                if alpha {
                    out[o + 3] = c[1];
                } else {
                    out[o..o + 3].copy_from_slice(&c);
                }
            }
        }
    }
    Ok(())
}

/// Decode image 0 of level 0 (`level` is that level's bytes): RGB8 for one slice, RGBA8
/// (alpha from the second slice) for two.
pub fn decode_etc1s(
    g: &Global,
    level: &[u8],
    (w, h): (u32, u32),
    slices: usize,
) -> Result<Vec<u8>, String> {
    let (w, h) = (w as usize, h as usize);
    let &(flags, ranges) = g
        .images
        .first()
        .ok_or("BasisLZ global data has no image descriptor")?;
    if flags & 2 != 0 {
        return Err("the first BasisLZ image is a P-frame (video is not read)".into());
    }
    let stride = if slices == 2 { 4 } else { 3 };
    let mut out = vec![255u8; w * h * stride];
    for (k, &(o, l)) in ranges.iter().enumerate().take(slices) {
        let name = ["RGB", "alpha"][k];
        if l == 0 || o.checked_add(l).is_none_or(|end| end > level.len()) {
            return Err(format!(
                "the {name} slice (offset {o}, {l} bytes) is outside level 0's {} bytes",
                level.len()
            ));
        }
        decode_slice(g, &level[o..o + l], (w, h), &mut out, stride, k == 1)?;
    }
    Ok(out)
}

/// Bytes of UASTC blocks (16 per 4×4 block, partial edge blocks whole) of a `w`×`h` image.
pub fn uastc_size((w, h): (u32, u32)) -> usize {
    w.div_ceil(4) as usize * h.div_ceil(4) as usize * 16
}

/// Where the blocks start in the KTX2 file [`uastc_ktx2`] writes: the 80-byte header, one
/// 24-byte level index entry and the 44-byte data format descriptor, to 16 bytes.
const UASTC_AT: usize = 160;

/// A minimal KTX2 file for `basisu`: one level of `len` bytes of UASTC blocks (left zero
/// for the caller to fill at [`UASTC_AT`]), no key/value data, a data format descriptor of
/// one UASTC sample (RGB, or RGBA when `alpha`). The crate only ever sees headers written
/// here, never the file's own: it trusts some header fields (a garbled level length makes
/// it allocate that much and abort, a garbled key/value length can make it index past its
/// input; measured, docs/textures-compressed.md), which `decode_uastc`'s callers have
/// checked by then.
fn uastc_ktx2((w, h): (u32, u32), len: usize, alpha: bool) -> Vec<u8> {
    let mut k = vec![0u8; UASTC_AT + len];
    let mut put = |o: usize, v: &[u8]| k[o..o + v.len()].copy_from_slice(v);
    put(0, b"\xabKTX 20\xbb\r\n\x1a\n");
    // vkFormat 0, typeSize 1, width, height, depth 0, layers 0, faces 1, levels 1,
    // supercompression 0.
    for (i, v) in [0, 1, w, h, 0, 0, 1, 1, 0].into_iter().enumerate() {
        put(12 + 4 * i, &v.to_le_bytes());
    }
    put(48, &104u32.to_le_bytes()); // DFD offset
    put(52, &44u32.to_le_bytes()); // DFD length
    put(80, &(UASTC_AT as u64).to_le_bytes()); // level 0: offset, length, uncompressed
    put(88, &(len as u64).to_le_bytes());
    put(96, &(len as u64).to_le_bytes());
    // DFD: total size; basic block (vendor 0, type 0, version 2, 40 bytes); colour model
    // 166 (UASTC), primaries BT.709, linear transfer; 4×4×1×1 texel block; 16 bytes per
    // plane; one sample of 128 bits, channel 0 (RGB) or 3 (RGBA).
    put(104, &44u32.to_le_bytes());
    put(112, &[2, 0, 40, 0, 166, 1, 1, 0, 3, 3, 0, 0, 16]);
    put(128, &[0, 0, 127, if alpha { 3 } else { 0 }]);
    put(136, &0u32.to_le_bytes());
    put(140, &u32::MAX.to_le_bytes());
    k
}

/// Level 0 of a UASTC KTX2 file to 8-bit texels: RGBA8 when `alpha` (the data format
/// descriptor's channel is RGBA or RRRG), else RGB8. `data` is the level's bytes as
/// stored; `zstd` is `Some(uncompressed length)` for Zstandard supercompression (scheme 2).
/// The blocks are decoded by the `basisu` crate (a port of basisu's own transcoder): its
/// RGBA32 target is the UASTC block decoded as the ASTC 4×4 block it stands for, in ASTC's
/// linear (not sRGB) decode mode, as basisu decodes it; the texture slot decides the
/// colour space, as for every other format.
pub fn decode_uastc(
    data: &[u8],
    zstd: Option<u64>,
    (w, h): (u32, u32),
    alpha: bool,
) -> Result<Vec<u8>, String> {
    let need = uastc_size((w, h));
    let mut ktx = uastc_ktx2((w, h), need, alpha);
    let blocks = &mut ktx[UASTC_AT..];
    match zstd {
        None if data.len() != need => {
            return Err(format!(
                "level 0 holds {} bytes, {w}x{h} in 4x4 blocks of 16 bytes needs {need}",
                data.len()
            ));
        }
        None => blocks.copy_from_slice(data),
        Some(u) if u != need as u64 => {
            return Err(format!(
                "level 0's uncompressed length is {u} bytes, {w}x{h} in 4x4 blocks of 16 bytes needs {need}"
            ));
        }
        Some(_) => zstd_inflate(data, blocks)?,
    }
    let t = basisu::Transcoder::new(&ktx)
        .map_err(|e| format!("basisu refuses the UASTC header ({e:?})"))?;
    let rgba = t
        .transcode(0, basisu::TargetFormat::Rgba32, basisu::DecodeFlags::NONE)
        .map_err(|_| bad_uastc_block(&ktx[UASTC_AT..], w))?;
    Ok(if alpha {
        rgba
    } else {
        rgba.chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    })
}

/// The error for blocks `basisu` does not decode: the first block that fails alone (a
/// UASTC mode that does not exist, or a layout the mode does not allow).
fn bad_uastc_block(blocks: &[u8], w: u32) -> String {
    let bx = w.div_ceil(4) as usize;
    let bad = blocks.chunks_exact(16).position(|b| {
        let mut one = uastc_ktx2((4, 4), 16, true);
        one[UASTC_AT..].copy_from_slice(b);
        basisu::Transcoder::new(&one)
            .and_then(|t| t.transcode(0, basisu::TargetFormat::Rgba32, basisu::DecodeFlags::NONE))
            .is_err()
    });
    match bad {
        Some(i) => format!(
            "UASTC block {i} (x {}, y {}) is not a valid UASTC block",
            i % bx * 4,
            i / bx * 4
        ),
        None => "basisu does not decode the UASTC blocks".into(),
    }
}

/// `s` on one line: every run of whitespace (newlines of a decoder's message included)
/// becomes one space.
pub(super) fn one_line(s: String) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Inflate a Zstandard frame (KTX2 supercompression scheme 2) into exactly `out`.
fn zstd_inflate(data: &[u8], out: &mut [u8]) -> Result<(), String> {
    use ruzstd::io::Read;
    let bad =
        |e: &dyn std::fmt::Display| one_line(format!("its Zstandard data does not inflate: {e}"));
    let mut src = data;
    let mut dec = ruzstd::StreamingDecoder::new(&mut src).map_err(|e| bad(&e))?;
    dec.read_exact(out).map_err(|e| {
        // The decoder's own message when it has one, else the error kind.
        let why = e
            .get_ref()
            .map_or_else(|| e.kind().to_string(), |m| m.to_string());
        one_line(format!(
            "its Zstandard data inflates to fewer than the {} bytes its level index says ({why})",
            out.len()
        ))
    })?;
    let mut extra = [0u8; 1];
    match dec.read(&mut extra) {
        Ok(0) => Ok(()),
        Ok(_) => Err(format!(
            "its Zstandard data inflates to more than the {} bytes its level index says",
            out.len()
        )),
        Err(e) => Err(bad(&e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pack (value, bit count) pairs least significant bit first; Huffman codes are given
    /// already bit-reversed by the caller.
    fn pack(fields: &[(u32, u32)]) -> Vec<u8> {
        let mut out = vec![0u8; 64];
        let mut at = 0;
        for &(v, n) in fields {
            for k in 0..n {
                if v >> k & 1 == 1 {
                    out[at / 8] |= 1 << (at % 8);
                }
                at += 1;
            }
        }
        out
    }

    /// A code sent most significant bit first, as (bits as they are read, length).
    fn code(c: u32, l: u32) -> (u32, u32) {
        (c.reverse_bits() >> (32 - l), l)
    }

    #[test]
    fn huffman_codes_are_deflates_canonical_codes() {
        // RFC 1951 3.2.2's example: lengths (3, 3, 3, 3, 3, 2, 4, 4) for A..H give the
        // codes 010 011 100 101 110 00 1110 1111.
        let h = Huffman::new(&[3, 3, 3, 3, 3, 2, 4, 4]).unwrap();
        let codes = [(0b010, 3), (0b011, 3), (0b100, 3), (0b101, 3), (0b110, 3)];
        let mut f: Vec<(u32, u32)> = codes.iter().map(|&(c, l)| code(c, l)).collect();
        f.extend([code(0b00, 2), code(0b1110, 4), code(0b1111, 4)]);
        let data = pack(&f);
        let b = &mut Bits::new(&data);
        let got: Vec<u32> = (0..8).map(|_| h.decode(b).unwrap()).collect();
        assert_eq!(got, [0, 1, 2, 3, 4, 5, 6, 7]);
        assert!(Huffman::new(&[1, 1, 1]).is_err(), "over-subscribed");
        // An incomplete code: the unused pattern is an error, not a symbol.
        let h = Huffman::new(&[1, 0, 2]).unwrap();
        let data = pack(&[code(0b11, 2)]);
        assert!(h.decode(&mut Bits::new(&data)).is_err());
    }

    #[test]
    fn huffman_tables_read_their_rle_code_lengths() {
        // 6 symbols, lengths [2, 2, 0, 0, 0, 1] sent as: 2, 2, "3 zeros" (17 + 0), 1.
        // Code-length code: symbols 1, 2 and 17 used, lengths 2, 2 and 1 -> canonical
        // 17 = 0, 1 = 10, 2 = 11. Order: 17 is the first entry, 2 the 17th, 1 the 19th.
        let mut f = vec![(6, 14), (19, 5), (1, 3)];
        f.extend([(0, 3); 15]);
        f.extend([(2, 3), (0, 3), (2, 3)]);
        f.extend([
            code(0b11, 2),
            code(0b11, 2),
            code(0, 1),
            (0, 3),
            code(0b10, 2),
        ]);
        let data = pack(&f);
        let b = &mut Bits::new(&data);
        let h = read_huffman(b).unwrap();
        // Lengths [2, 2, 0, 0, 0, 1]: 5 = 0, 0 = 10, 1 = 11.
        let data = pack(&[code(0, 1), code(0b10, 2), code(0b11, 2)]);
        let b = &mut Bits::new(&data);
        let got: Vec<u32> = (0..3).map(|_| h.decode(b).unwrap()).collect();
        assert_eq!(got, [5, 0, 1]);
    }

    #[test]
    fn etc1s_palette_follows_the_kdfs_examples() {
        // KDFS ETC1: R = 28, G = 4, B = 3 expand to (231, 33, 24); table codeword 2 is
        // [-29, -9, 9, 29], and 231 + 29 clamps to 255.
        let p = palette(Endpoint {
            rgb: [28, 4, 3],
            inten: 2,
        });
        assert_eq!(p[0], [202, 4, 0]);
        assert_eq!(p[1], [222, 24, 15]);
        assert_eq!(p[2], [240, 42, 33]);
        assert_eq!(p[3], [255, 62, 53]);
    }

    #[test]
    fn bit_reader_reports_overrun() {
        let b = &mut Bits::new(&[0xff]);
        assert_eq!(b.get(8), 0xff);
        assert!(b.check("x").is_ok());
        assert_eq!(b.get(3), 0);
        assert_eq!(b.check("x").unwrap_err(), "x is truncated");
    }
}
