//! A fast deflate coder (RFC 1951) for filtered image rows, one independent piece per band.
//!
//! Takes: a band of PNG-filtered bytes. Produces: that band's deflate blocks, byte-aligned,
//! so bands coded on different threads concatenate into one valid stream (the PNG writer,
//! `png.rs`, joins them inside one zlib wrapper).
//!
//! Why this way: a rendered frame after the Paeth filter is mostly small residuals (0, ±1)
//! with runs of zeros in flat regions, so the coder does only two things — runs of a
//! repeated byte become distance-1 matches, everything else is a literal — and spends its
//! effort on the entropy code instead: each band gets its own Huffman code built from its
//! own histogram (one dynamic block). No hash chains, no lazy matching: those buy a few
//! percent of size at several times the time, and `--png best` exists for small files.
//! Runs are found once per band (32 positions per compare, `simd::eq_prev_mask32`) into a
//! short list; the counts are a byte histogram corrected by that list, and the emit pass
//! codes the literal stretches between runs two bytes per table load: a per-band pair
//! table (65 536 entries, `b0 | b1 << 8` → both codes and their summed length), two pairs
//! per flush. Measured (2026-12-18 fourth pass, 1080p `spheres`, one thread): against one
//! load per byte and three codes per flush, 79.6 → 75.3 M instructions and 11.2 → 10.8 ms
//! CPU per encode, for +1.8% size (the 12-bit limit below).
//!
//! The code lengths are length-limited Huffman (12 bits for literals/lengths, so a pair
//! fits a `u32` entry; 7 for the code-length code): the optimal tree from a two-queue
//! merge; when it is too deep, lengths are clamped and the Kraft overflow repaid on the
//! counts per length (one tree build; halving all counts and rebuilding, the earlier rule,
//! took ~10 rebuilds per band at 12 bits); optimal when no clamp is needed, a complete
//! code close to optimal otherwise. A band ends with an empty stored block (a "sync flush") when more
//! bands follow, or with the final bit set on its one block when it is the last.

use crate::simd::eq_prev_mask32;

/// Longest match deflate allows.
const MAX_MATCH: usize = 258;
/// A run of equal bytes shorter than this stays literals: a zero literal costs 1–2 bits
/// here, a match ~9–12. Measured on the 1080p `spheres` frame: 6 gave the smallest file of
/// 4, 6, 8 and 12 (within 0.3% of each other).
const MIN_RUN: usize = 6;
/// Literal/length alphabet: 256 literals, end of block, 29 length codes.
const NLIT: usize = 286;
const END: usize = 256;
/// The order the code-length code's lengths are stored in (RFC 1951, 3.2.7).
const CL_ORDER: [usize; 19] = [
    16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15,
];

/// Bits into bytes, least significant bit first.
///
/// The bytes go to a zero-filled scratch buffer at `pos` (grown by doubling), so a flush
/// is one unconditional 8-byte store that advances `pos` by the whole bytes pending — no
/// branch on how many, no per-flush capacity check. Measured on the 1080p `spheres` frame:
/// the earlier writer (`if n >= 32` then push 4 bytes) spent most of the emit pass on that
/// branch and on `Vec` growth checks.
pub struct BitWriter {
    buf: Vec<u8>,
    pos: usize,
    acc: u64,
    n: u32,
}

impl BitWriter {
    pub fn with_capacity(bytes: usize) -> Self {
        Self {
            buf: vec![0; bytes.max(16)],
            pos: 0,
            acc: 0,
            n: 0,
        }
    }
    /// Make room for `k` more bytes after `pos`.
    #[inline(always)]
    fn room(&mut self, k: usize) {
        if self.buf.len() < self.pos + k {
            let len = (self.pos + k).max(2 * self.buf.len());
            self.buf.resize(len, 0);
        }
    }
    /// Store the accumulator and keep only the bits of the last partial byte (n ≤ 63 in,
    /// n ≤ 7 out). The caller has made room for 8 bytes.
    #[inline(always)]
    fn flush(&mut self) {
        self.buf[self.pos..self.pos + 8].copy_from_slice(&self.acc.to_le_bytes());
        let whole = self.n >> 3;
        self.pos += whole as usize;
        // whole ≤ 7, so the shift is < 64.
        self.acc >>= whole * 8;
        self.n &= 7;
    }
    /// Append the low `len` (≤ 32) bits of `bits`.
    #[inline(always)]
    pub fn put(&mut self, bits: u32, len: u32) {
        self.acc |= (bits as u64) << self.n;
        self.n += len;
        if self.n >= 32 {
            self.room(8);
            self.flush();
        }
    }
    /// Append the literal codes of `bytes` two at a time from the pair table `pairs`
    /// (see [`pair_table`]: index `b0 | b1 << 8`, entry code | length << 27, each pair at
    /// most 24 bits): two pairs (≤ 48 bits, on top of ≤ 7 pending) per flush; an odd last
    /// byte (or up to three) from `codes`.
    #[inline(always)]
    pub fn put_pairs(&mut self, bytes: &[u8], pairs: &[u32], codes: &[u32; NLIT]) {
        if self.n >= 8 {
            self.room(8);
            self.flush();
        }
        let pairs = &pairs[..1 << 16];
        for piece in bytes.chunks(1024) {
            // ≤ 12 bits a byte: 2 bytes of room a byte is plenty.
            self.room(2 * piece.len() + 16);
            let mut quads = piece.chunks_exact(4);
            for q in &mut quads {
                let e0 = pairs[(q[0] as usize) | (q[1] as usize) << 8];
                let e1 = pairs[(q[2] as usize) | (q[3] as usize) << 8];
                self.acc |= ((e0 & PAIR_CODE) as u64) << self.n;
                self.n += e0 >> 27;
                self.acc |= ((e1 & PAIR_CODE) as u64) << self.n;
                self.n += e1 >> 27;
                self.flush();
            }
            for &b in quads.remainder() {
                let c = codes[b as usize];
                self.put(c & 0xffff, c >> 16);
            }
        }
    }
    /// Pad with zero bits to a byte boundary and write out what is pending.
    pub fn align(&mut self) {
        self.room(8);
        self.n = self.n.div_ceil(8) * 8;
        self.flush();
        self.acc = 0;
    }
    /// Append whole bytes (after [`Self::align`]).
    pub fn bytes(&mut self, b: &[u8]) {
        debug_assert_eq!(self.n, 0);
        self.room(b.len());
        self.buf[self.pos..self.pos + b.len()].copy_from_slice(b);
        self.pos += b.len();
    }
    /// The bytes written so far (after [`Self::align`]: all of them).
    pub fn written(&self) -> &[u8] {
        &self.buf[..self.pos]
    }
    /// Start over, keeping the scratch buffer (what lies past `pos` is never read).
    pub fn clear(&mut self) {
        self.pos = 0;
        self.acc = 0;
        self.n = 0;
    }
    /// The bytes written (call [`Self::align`] first to include the last partial byte).
    pub fn finish(mut self) -> Vec<u8> {
        self.buf.truncate(self.pos);
        self.buf
    }
}

/// Match length → (length symbol, extra-bit count, extra value), for 3..=258, by the rule of
/// RFC 1951, 3.2.5: symbols 257–264 are lengths 3–10, then groups of four symbols with 1–5
/// extra bits, and 285 is 258.
fn length_symbol(len: usize) -> (usize, u32, u32) {
    debug_assert!((3..=MAX_MATCH).contains(&len));
    if len == MAX_MATCH {
        return (285, 0, 0);
    }
    if len <= 10 {
        return (257 + len - 3, 0, 0);
    }
    let mut base = 11;
    let mut sym = 265;
    for extra in 1..=5u32 {
        for _ in 0..4 {
            let span = 1usize << extra;
            if len < base + span {
                return (sym, extra, (len - base) as u32);
            }
            base += span;
            sym += 1;
        }
    }
    unreachable!("length {len} has a symbol")
}

/// Runs of one band: `(start, len)` where `data[start..start + len]` all equal
/// `data[start - 1]`, `MIN_RUN ≤ len ≤ 258`, taken greedily from the left (each at the
/// first position where `MIN_RUN` bytes repeat their predecessor). Both passes of the coder
/// read this one list, so the histogram and the emitted symbols agree by construction.
/// 32 positions are tested at a time (`simd::eq_prev_mask32`); a window with no run start
/// is skipped whole.
pub fn find_runs(data: &[u8]) -> Vec<(usize, usize)> {
    let n = data.len();
    let mut runs = Vec::new();
    // Length of the run at `start` (bytes equal to data[start - 1], at most 258): 32
    // positions per compare, the first unequal one ends it.
    let run_len = |start: usize| {
        let lim = MAX_MATCH.min(n - start);
        let mut len = 0;
        while len + 32 <= lim {
            let ones = eq_prev_mask32(data, start + len).trailing_ones() as usize;
            len += ones;
            if ones < 32 {
                return len;
            }
        }
        let prev = data[start - 1];
        len + data[start + len..start + lim]
            .iter()
            .take_while(|&&b| b == prev)
            .count()
    };
    // Window starts whose 32 bits are all trusted: a run start at bit k needs bits
    // k..k + MIN_RUN, so only k <= 32 - MIN_RUN is decided inside one window.
    const SURE: usize = 32 - MIN_RUN + 1;
    let mut i = 1;
    while i + 32 <= n {
        let m = eq_prev_mask32(data, i);
        let mut r = m;
        for s in 1..MIN_RUN {
            r &= m >> s;
        }
        r &= (1u32 << SURE) - 1;
        if r == 0 {
            i += SURE;
            continue;
        }
        let start = i + r.trailing_zeros() as usize;
        let len = run_len(start);
        runs.push((start, len));
        i = start + len;
    }
    while i < n {
        let len = run_len(i);
        if len >= MIN_RUN {
            runs.push((i, len));
            i += len;
        } else {
            i += 1;
        }
    }
    runs
}

/// Bytes per histogram sample, and one sample every `SAMPLE_EVERY` of them.
const SAMPLE_BYTES: usize = 256;
const SAMPLE_EVERY: usize = 4;

/// Estimated byte counts of `data` from every fourth 256-byte piece (scaled by 4), in four
/// interleaved tables (no store-to-load chain on repeated bytes). The code built from an
/// estimate is still exact to decode — every literal keeps a count ≥ 1 (see
/// [`compress_band`]) — it is only a little longer than optimal: measured on the 1080p
/// `spheres` frame, the sampled code costs +0.1% of size for a quarter of the counting.
fn histogram(data: &[u8]) -> [u32; 256] {
    let mut t = [[0u32; 256]; 4];
    for piece in data.chunks(SAMPLE_BYTES).step_by(SAMPLE_EVERY) {
        let mut quads = piece.chunks_exact(4);
        for c in &mut quads {
            t[0][c[0] as usize] += 1;
            t[1][c[1] as usize] += 1;
            t[2][c[2] as usize] += 1;
            t[3][c[3] as usize] += 1;
        }
        for &b in quads.remainder() {
            t[0][b as usize] += 1;
        }
    }
    let scale = if data.len() > SAMPLE_BYTES {
        SAMPLE_EVERY as u32
    } else {
        1
    };
    std::array::from_fn(|k| (t[0][k] + t[1][k] + t[2][k] + t[3][k]) * scale)
}

/// Length-limited Huffman code lengths for `freq` (0 for unused symbols). At least two
/// symbols get a length whenever any is used (a complete code, which every inflater
/// accepts).
pub fn code_lengths(freq: &[u32], limit: u8) -> Vec<u8> {
    let mut w: Vec<u64> = freq.iter().map(|&f| f as u64).collect();
    let used = w.iter().filter(|&&f| f > 0).count();
    if used == 0 {
        return vec![0; freq.len()];
    }
    if used == 1 {
        // Pair the one symbol with another so the code is complete.
        let other = if w[0] == 0 { 0 } else { 1 };
        w[other] = 1;
    }
    let mut lens = huffman_lengths(&w);
    if lens.iter().all(|&l| l <= limit) {
        return lens;
    }
    // Too deep: clamp to `limit` and repay the Kraft overflow on the counts per length.
    // In units of 2^-limit the clamped code sums to k > 2^limit (an integer); each step
    // turns the deepest leaf shorter than `limit` into a node with two leaves one level down, one
    // of them a leaf taken from `limit`, which lowers k by exactly 1. Then the symbols, most
    // frequent first, take the lengths shortest first. One tree build; the halving of all
    // counts used before needed ~10 rebuilds per band at a 12-bit limit.
    let limit = limit as usize;
    let mut count = vec![0u64; limit + 1];
    for &l in lens.iter().filter(|&&l| l > 0) {
        count[(l as usize).min(limit)] += 1;
    }
    let cap = 1u64 << limit;
    let mut k: u64 = (1..=limit).map(|l| count[l] << (limit - l)).sum();
    while k > cap {
        // A leaf shorter than `limit` exists: with every leaf at `limit`, k = leaves ≤ cap.
        let mut bits = limit - 1;
        while count[bits] == 0 {
            bits -= 1;
        }
        count[bits] -= 1;
        count[bits + 1] += 2;
        count[limit] -= 1;
        k -= 1;
    }
    let mut order: Vec<usize> = (0..w.len()).filter(|&s| w[s] > 0).collect();
    order.sort_unstable_by_key(|&s| (std::cmp::Reverse(w[s]), s));
    let mut next = order.into_iter();
    for (l, &c) in count.iter().enumerate().skip(1) {
        for _ in 0..c {
            lens[next.next().expect("as many lengths as symbols")] = l as u8;
        }
    }
    lens
}

/// Unlimited optimal Huffman code lengths (two-queue merge over the sorted leaves).
fn huffman_lengths(w: &[u64]) -> Vec<u8> {
    let mut leaves: Vec<(u64, usize)> = w
        .iter()
        .enumerate()
        .filter(|(_, f)| **f > 0)
        .map(|(s, f)| (*f, s))
        .collect();
    leaves.sort_unstable();
    let m = leaves.len();
    // Nodes 0..m are leaves (sorted), m.. internal nodes in creation order (their weights
    // are non-decreasing, so two queues give the two lightest in O(1)).
    let mut weight: Vec<u64> = leaves.iter().map(|l| l.0).collect();
    let mut parent = vec![usize::MAX; 2 * m - 1];
    let (mut li, mut ni) = (0usize, m);
    for _ in 0..m - 1 {
        let mut pick = || {
            if li < m && (ni >= weight.len() || weight[li] <= weight[ni]) {
                li += 1;
                li - 1
            } else {
                ni += 1;
                ni - 1
            }
        };
        let (a, b) = (pick(), pick());
        let node = weight.len();
        weight.push(weight[a] + weight[b]);
        parent[a] = node;
        parent[b] = node;
    }
    // Depths from the root down (parents are created after their children).
    let mut depth = vec![0u8; 2 * m - 1];
    for v in (0..2 * m - 2).rev() {
        depth[v] = depth[parent[v]].saturating_add(1);
    }
    let mut lens = vec![0u8; w.len()];
    for (k, &(_, s)) in leaves.iter().enumerate() {
        lens[s] = depth[k];
    }
    lens
}

/// Canonical codes (RFC 1951, 3.2.2) for `lens`, bit-reversed for the LSB-first stream.
pub fn canonical_codes(lens: &[u8]) -> Vec<u32> {
    let max = lens.iter().copied().max().unwrap_or(0) as usize;
    let mut count = vec![0u32; max + 1];
    for &l in lens.iter().filter(|&&l| l > 0) {
        count[l as usize] += 1;
    }
    let mut next = vec![0u32; max + 2];
    let mut code = 0u32;
    for bits in 1..=max {
        code = (code + count[bits - 1]) << 1;
        next[bits] = code;
    }
    lens.iter()
        .map(|&l| {
            if l == 0 {
                return 0;
            }
            let c = next[l as usize];
            next[l as usize] += 1;
            c.reverse_bits() >> (32 - l as u32)
        })
        .collect()
}

/// Longest literal/length code: 12 bits, so that two literals (≤ 24 bits) and their summed
/// length (5 bits) share one `u32` of the pair table, and two pairs fit one flush.
const LIT_LIMIT: u8 = 12;
/// The code bits of a pair-table entry (its length is above them, from bit 27).
const PAIR_CODE: u32 = (1 << 27) - 1;

/// The pair table of a literal code: for every two bytes `b0, b1`, entry `b0 | b1 << 8` is
/// b0's code followed by b1's (LSB-first: `code0 | code1 << len0`) | `(len0 + len1) << 27`.
/// `codes[b]` = code | length << 16, lengths ≤ [`LIT_LIMIT`]. 65 536 entries, built row
/// by row (`b1` fixed: one shift by each `len0` — eight lanes per AVX2 variable shift when
/// the compiler vectorizes it) into `t`, the caller's reused scratch.
pub fn pair_table(codes: &[u32; NLIT], t: &mut Vec<u32>) {
    // Refilled by `extend`, not zeroed first: the 256 KiB memset per scratch was 2 M
    // instructions per 1080p encode.
    t.clear();
    let base: [u32; 256] = std::array::from_fn(|b| (codes[b] & 0xffff) | (codes[b] >> 16) << 27);
    let len: [u32; 256] = std::array::from_fn(|b| codes[b] >> 16);
    for &c in &codes[..256] {
        let (c1, l1) = (c & 0xffff, (c >> 16) << 27);
        t.extend(base.iter().zip(&len).map(|(&bs, &l0)| (bs + l1) | c1 << l0));
    }
}

/// Code one band of filtered bytes as one dynamic-Huffman block into `w`; `last` sets the
/// final bit, otherwise an empty stored block follows so the band ends byte-aligned.
pub fn compress_band(data: &[u8], last: bool, w: &mut BitWriter, pairs: &mut Vec<u32>) {
    // Pass 1: the symbol counts — every byte a literal, minus the bytes the runs cover,
    // plus one length symbol per run (exact: from the run list).
    let runs = find_runs(data);
    let hist = histogram(data);
    // Literals: the (estimated) byte counts less the bytes the runs cover, at least 1 each
    // so that every byte has a code whatever the estimate missed.
    let mut run_bytes = [0u32; 256];
    let mut freq = [0u32; NLIT];
    for &(start, len) in &runs {
        run_bytes[data[start - 1] as usize] += len as u32;
        freq[length_symbol(len).0] += 1;
    }
    for b in 0..256 {
        freq[b] = hist[b].saturating_sub(run_bytes[b]).max(1);
    }
    freq[END] = 1;
    let lit_lens = code_lengths(&freq, LIT_LIMIT);
    let lit_codes = canonical_codes(&lit_lens);
    // Distances: only distance 1 (code 0); two codes of one bit keep the code complete.
    let dist_lens: [u8; 2] = [1, 1];
    let nlit = 257
        + lit_lens[257..]
            .iter()
            .rposition(|&l| l > 0)
            .map_or(0, |p| p + 1);
    write_header(w, last, &lit_lens[..nlit], &dist_lens);
    // Pass 2: emit. Literal codes packed as code | len << 16 (for matches and odd bytes) and
    // the pair table built from them (two literals per load, see `BitWriter::put_pairs`).
    let lit: [u32; NLIT] = std::array::from_fn(|s| lit_codes[s] | (lit_lens[s] as u32) << 16);
    pair_table(&lit, pairs);
    let dist0 = canonical_codes(&dist_lens)[0];
    let mut at = 0;
    for &(start, len) in runs.iter().chain(std::iter::once(&(data.len(), 0))) {
        w.put_pairs(&data[at..start], pairs, &lit);
        if len > 0 {
            let (sym, extra, value) = length_symbol(len);
            let c = lit[sym];
            w.put(c & 0xffff, c >> 16);
            if extra > 0 {
                w.put(value, extra);
            }
            w.put(dist0, 1);
        }
        at = start + len;
    }
    let c = lit[END];
    w.put(c & 0xffff, c >> 16);
    if !last {
        // Empty stored block: BFINAL 0, BTYPE 00, align, LEN 0, NLEN 0xffff.
        w.put(0, 3);
        w.align();
        w.bytes(&[0, 0, 0xff, 0xff]);
    } else {
        w.align();
    }
}

/// The dynamic block header: BFINAL, BTYPE = 2, the code-length code and the run-length
/// coded literal/length and distance code lengths (RFC 1951, 3.2.7).
fn write_header(w: &mut BitWriter, last: bool, lit_lens: &[u8], dist_lens: &[u8]) {
    let all: Vec<u8> = lit_lens.iter().chain(dist_lens).copied().collect();
    // (symbol, extra bits, extra value) of the code-length alphabet.
    let mut cl: Vec<(usize, u32, u32)> = Vec::new();
    let mut i = 0;
    while i < all.len() {
        let v = all[i];
        let mut run = all[i..].iter().take_while(|&&x| x == v).count();
        i += run;
        if v == 0 {
            while run >= 11 {
                let r = run.min(138);
                cl.push((18, 7, (r - 11) as u32));
                run -= r;
            }
            if run >= 3 {
                cl.push((17, 3, (run - 3) as u32));
                run = 0;
            }
        } else {
            cl.push((v as usize, 0, 0));
            run -= 1;
            while run >= 3 {
                let r = run.min(6);
                cl.push((16, 2, (r - 3) as u32));
                run -= r;
            }
        }
        for _ in 0..run {
            cl.push((v as usize, 0, 0));
        }
    }
    let mut cl_freq = [0u32; 19];
    for &(s, _, _) in &cl {
        cl_freq[s] += 1;
    }
    let cl_lens = code_lengths(&cl_freq, 7);
    let cl_codes = canonical_codes(&cl_lens);
    let ncl = 4.max(1 + CL_ORDER.iter().rposition(|&s| cl_lens[s] > 0).unwrap_or(0));
    w.put(last as u32, 1);
    w.put(2, 2);
    w.put((lit_lens.len() - 257) as u32, 5);
    w.put((dist_lens.len() - 1) as u32, 5);
    w.put((ncl - 4) as u32, 4);
    for &s in &CL_ORDER[..ncl] {
        w.put(cl_lens[s] as u32, 3);
    }
    for (s, extra, value) in cl {
        w.put(cl_codes[s], cl_lens[s] as u32);
        if extra > 0 {
            w.put(value, extra);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_symbols_follow_the_rfc_table() {
        // Spot values of RFC 1951 3.2.5's table.
        assert_eq!(length_symbol(3), (257, 0, 0));
        assert_eq!(length_symbol(10), (264, 0, 0));
        assert_eq!(length_symbol(11), (265, 1, 0));
        assert_eq!(length_symbol(12), (265, 1, 1));
        assert_eq!(length_symbol(19), (269, 2, 0));
        assert_eq!(length_symbol(35), (273, 3, 0));
        assert_eq!(length_symbol(67), (277, 4, 0));
        assert_eq!(length_symbol(131), (281, 5, 0));
        assert_eq!(length_symbol(257), (284, 5, 30));
        assert_eq!(length_symbol(258), (285, 0, 0));
    }

    /// Kraft sum of a code: exactly 1 for a complete prefix code.
    fn kraft(lens: &[u8]) -> f64 {
        lens.iter()
            .filter(|&&l| l > 0)
            .map(|&l| 0.5f64.powi(l as i32))
            .sum()
    }

    #[test]
    fn code_lengths_are_complete_and_limited() {
        // Fibonacci counts force an unlimited tree as deep as the alphabet.
        let mut fib = vec![1u32, 1];
        while fib.len() < 40 {
            let k = fib.len();
            fib.push(fib[k - 1].saturating_add(fib[k - 2]));
        }
        for (freq, limit) in [
            (fib.clone(), 15u8),
            (fib[..19].to_vec(), 7),
            (vec![5, 0, 0, 7, 1], 15),
            (vec![0, 0, 9], 15),
            ((0..286).map(|i| (i * 7919 % 1000) as u32).collect(), 15),
        ] {
            let lens = code_lengths(&freq, limit);
            assert!(lens.iter().all(|&l| l <= limit), "{lens:?}");
            assert!((kraft(&lens) - 1.0).abs() < 1e-12, "{lens:?}");
            for (f, l) in freq.iter().zip(&lens) {
                assert!(*f == 0 || *l > 0, "used symbol without a code");
            }
        }
        // The unlimited case is optimal: equal counts over 8 symbols give 3 bits each.
        assert_eq!(code_lengths(&[4; 8], 15), vec![3; 8]);
    }

    #[test]
    fn canonical_codes_match_the_rfc_example() {
        // RFC 1951 3.2.2: lengths (3, 3, 3, 3, 3, 2, 4, 4) give codes 010, 011, 100, 101,
        // 110, 00, 1110, 1111 (here bit-reversed).
        let codes = canonical_codes(&[3, 3, 3, 3, 3, 2, 4, 4]);
        let want = [0b010u32, 0b011, 0b100, 0b101, 0b110, 0b00, 0b1110, 0b1111];
        let lens = [3u32, 3, 3, 3, 3, 2, 4, 4];
        for k in 0..8 {
            assert_eq!(
                codes[k],
                want[k].reverse_bits() >> (32 - lens[k]),
                "symbol {k}"
            );
        }
    }
}
