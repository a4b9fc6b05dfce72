//! The pair gathers of `simd` (a bilinear lookup's two horizontal taps in one load per
//! lane): every lane, bit for bit, equals reading the table, on the fast path and on the
//! fallback at the table's end; the record transposes and the vector index checks.

use specula::internals::simd::{
    F8, all_same, gather_pair2x8, gather_rgb_pair8, gather_rgba_pair8, gather_rows4, gather_rows8,
    max_index,
};

/// Index sets: scattered, all equal (a magnified texel), and ending at the largest index
/// allowed (`len − 2`, whose second tap is the last record: the RGB gather's fallback) and
/// the one before it.
fn index_sets(len: u32) -> Vec<[u32; 8]> {
    vec![
        [3, 0, 17, 5, 5, 9, 1, 12],
        [7; 8],
        [0, 1, 2, 3, 4, 5, 6, len - 2],
        [len - 3, 0, len - 3, 2, 9, len - 4, 1, 3],
        [len - 2; 8],
    ]
}

fn bits(v: F8) -> [u32; 8] {
    v.to_array().map(f32::to_bits)
}

#[test]
fn rgb_pair_gather_reads_both_taps_of_every_lane() {
    let table: Vec<[f32; 3]> = (0..23)
        .map(|i| [i as f32 + 0.25, -(i as f32) - 0.5, i as f32 * 3.0 + 0.125])
        .collect();
    for idx in index_sets(table.len() as u32) {
        let (l, r) = gather_rgb_pair8(&table, idx);
        for c in 0..3 {
            let want_l = idx.map(|i| table[i as usize][c].to_bits());
            let want_r = idx.map(|i| table[i as usize + 1][c].to_bits());
            assert_eq!(bits(l[c]), want_l, "left, channel {c}, {idx:?}");
            assert_eq!(bits(r[c]), want_r, "right, channel {c}, {idx:?}");
        }
    }
}

#[test]
fn rgba_pair_gather_reads_both_taps_of_every_lane() {
    let table: Vec<[f32; 4]> = (0..23)
        .map(|i| {
            [
                i as f32 + 0.25,
                -(i as f32) - 0.5,
                i as f32 * 3.0 + 0.125,
                99.0,
            ]
        })
        .collect();
    for idx in index_sets(table.len() as u32) {
        let (l, r) = gather_rgba_pair8(&table, idx);
        for c in 0..3 {
            let want_l = idx.map(|i| table[i as usize][c].to_bits());
            let want_r = idx.map(|i| table[i as usize + 1][c].to_bits());
            assert_eq!(bits(l[c]), want_l, "left, channel {c}, {idx:?}");
            assert_eq!(bits(r[c]), want_r, "right, channel {c}, {idx:?}");
        }
    }
}

#[test]
fn two_float_pair_gather_reads_both_records_of_every_lane() {
    let table: Vec<[f32; 2]> = (0..23)
        .map(|i| [i as f32 + 0.25, -(i as f32) - 0.5])
        .collect();
    for idx in index_sets(table.len() as u32) {
        let [ax, ay, bx, by] = gather_pair2x8(&table, idx);
        let want = |off: usize, c: usize| idx.map(|i| table[i as usize + off][c].to_bits());
        assert_eq!(bits(ax), want(0, 0), "{idx:?}");
        assert_eq!(bits(ay), want(0, 1), "{idx:?}");
        assert_eq!(bits(bx), want(1, 0), "{idx:?}");
        assert_eq!(bits(by), want(1, 1), "{idx:?}");
    }
}

#[test]
#[should_panic(expected = "out of")]
fn pair_gather_past_the_end_panics() {
    let table = vec![[0.0f32; 4]; 4];
    gather_rgba_pair8(&table, [0, 0, 0, 3, 0, 0, 0, 0]);
}

/// A record of 19 fields like the shader's triangle record (`ShadeTri`).
struct Rec {
    f: [f32; 12],
}

#[test]
fn row_gathers_transpose_every_field_of_every_lane() {
    let items: Vec<Rec> = (0..23)
        .map(|i| Rec {
            f: std::array::from_fn(|k| i as f32 * 100.0 + k as f32 + 0.5),
        })
        .collect();
    for idx in index_sets(items.len() as u32) {
        let r8 = gather_rows8(&items, idx, |r| std::array::from_fn(|k| r.f[k]));
        let r4 = gather_rows4(&items, idx, |r| std::array::from_fn(|k| r.f[8 + k]));
        for (k, got) in r8.iter().chain(&r4).enumerate() {
            let want = idx.map(|i| items[i as usize].f[k].to_bits());
            assert_eq!(bits(*got), want, "field {k}, {idx:?}");
        }
    }
}

#[test]
fn index_checks_are_unsigned_and_exact() {
    assert_eq!(max_index([3, 0, 17, 5, 5, 9, 1, 12]), 17);
    // An index of 2³¹ or more must not read as negative (the bounds check would pass).
    assert_eq!(max_index([0, 0, 0, 0x8000_0000, 0, 0, 0, 0]), 0x8000_0000);
    assert_eq!(
        max_index([u32::MAX, 0, 0, 0, 0, 0, 0, 1]),
        u32::MAX as usize
    );
    assert!(all_same([7; 8]));
    for lane in 0..8 {
        let mut idx = [7; 8];
        idx[lane] = 8;
        assert!(!all_same(idx), "lane {lane}");
    }
}
