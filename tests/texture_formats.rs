//! Texture images in WebP (`EXT_texture_webp`) and KTX2 (`KHR_texture_basisu`): the models
//! of tests/data/textures (scripts/make-test-textures: one cube, its three brick maps as
//! PNG, lossless WebP, lossy WebP with the PNGs as fallback, uncompressed KTX2) decode to
//! the PNG original's texels and pictures, the refused formats fall back or fail with one
//! line naming the file, and broken images never panic.

use crate::common::temp_dir;
use crate::gltf::glb_edit;
use serde_json::json;
use specula::internals::scene::{self, Scene};
use std::path::{Path, PathBuf};

fn data(f: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/textures")
        .join(f)
}

fn load(p: &Path) -> Scene {
    scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

/// Level-0 texels of the cube material's three maps (base colour, metallic-roughness,
/// normal), as stored.
fn maps(s: &Scene) -> Vec<Vec<[f32; 4]>> {
    let t = s.materials[0].textures;
    [t.base_color, t.metallic_roughness, t.normal]
        .iter()
        .map(|id| {
            let tex = &s.textures.textures[id.expect("slot is set") as usize];
            let l = tex.levels[0];
            assert_eq!((l.width, l.height), (64, 64));
            (0..l.width * l.height)
                .map(|i| s.textures.texel(tex.format, l.offset + i))
                .collect()
        })
        .collect()
}

fn render(s: Scene) -> specula::Image {
    let p = specula::Prepared::new(s).unwrap();
    p.render_size(128, 96, &specula::RenderOptions::default())
        .unwrap()
}

/// The bytes of image `i` of a GLB (its buffer view in the BIN chunk).
fn image_bytes(glb: &[u8], i: usize) -> Vec<u8> {
    let mut out = Vec::new();
    glb_edit(glb, |j, bin| {
        let v = &j["bufferViews"][j["images"][i]["bufferView"].as_u64().unwrap() as usize];
        let o = v["byteOffset"].as_u64().unwrap() as usize;
        let l = v["byteLength"].as_u64().unwrap() as usize;
        out = bin[o..o + l].to_vec();
    });
    out
}

/// Byte offset in the BIN chunk of image `i`'s data.
fn image_offset(j: &serde_json::Value, i: usize) -> usize {
    let v = &j["bufferViews"][j["images"][i]["bufferView"].as_u64().unwrap() as usize];
    v["byteOffset"].as_u64().unwrap() as usize
}

#[test]
fn webp_and_ktx2_textures_decode_to_the_png_texels() {
    let png = load(&data("bricks_png.glb"));
    assert!(png.warnings.is_empty(), "{:?}", png.warnings);
    let want = maps(&png);
    for f in ["bricks_webp_lossless.glb", "bricks_ktx2.glb"] {
        let bytes = std::fs::read(data(f)).unwrap();
        // No core image: the file is only readable through its extension.
        assert!(!bytes.windows(9).any(|w| w == b"image/png"), "{f}");
        let s = load(&data(f));
        assert!(s.warnings.is_empty(), "{f}: {:?}", s.warnings);
        let got = maps(&s);
        for (m, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(g == w, "{f}: map {m} differs from the PNG's");
        }
    }
    // Lossy WebP: the extension's image is read, not the PNG fallback the file also holds
    // (its texels differ), and it decodes as libwebp decodes it.
    let s = load(&data("bricks_webp_lossy.glb"));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let got = maps(&s);
    let libwebp = maps(&load(&data("bricks_webp_lossy_libwebp.glb")));
    for m in 0..3 {
        let (codec, codec_max) = diff(&got[m], &want[m]);
        let (dec, dec_max) = diff(&got[m], &libwebp[m]);
        println!(
            "lossy WebP map {m}: vs PNG mean {codec:.5} max {codec_max:.4}; vs libwebp's decoding mean {dec:.5} max {dec_max:.4}"
        );
        assert!(got[m] != want[m], "map {m}: the lossy WebP was not used");
        // Measured (Pillow 11.3.0 / libwebp 1.5.0, quality 90): against libwebp's own
        // decoding mean 0 and max 0 for all three maps (bit-identical), bound LOSSY_DECODE;
        // against the PNG the codec's own loss, bound LOSSY_CODEC.
        assert!(
            dec_max <= LOSSY_DECODE,
            "map {m}: {dec_max} from libwebp's decoding"
        );
        assert!(codec < LOSSY_CODEC, "map {m}: mean {codec} from the PNG");
    }
}

/// Largest texel difference allowed between our WebP decoding and libwebp's (see the test).
const LOSSY_DECODE: f32 = 0.0;
/// Bound on the mean texel difference of the lossy WebP maps from the PNG: measured
/// 0.0322 (base colour, linear units), 0.0151 (metallic-roughness), 0.0535 (normal) —
/// 4:2:0 chroma subsampling on 64x64 bricks with sharp red/grey edges. The bound only
/// holds the script's encoder settings; the decoder is held by LOSSY_DECODE.
const LOSSY_CODEC: f32 = 0.07;

/// Mean and largest |a - b| over the RGB channels of two texel lists.
fn diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> (f32, f32) {
    let d: Vec<f32> = a
        .iter()
        .zip(b)
        .flat_map(|(x, y)| (0..3).map(move |c| (x[c] - y[c]).abs()))
        .collect();
    (
        d.iter().sum::<f32>() / d.len() as f32,
        d.iter().cloned().fold(0.0, f32::max),
    )
}

#[test]
fn webp_and_ktx2_models_render_like_the_png_original() {
    let want = render(load(&data("bricks_png.glb")));
    assert!(
        want.stats().unwrap().visible_pixels > 3000,
        "the cube is in view"
    );
    for f in ["bricks_webp_lossless.glb", "bricks_ktx2.glb"] {
        let m = specula::compare(&want, &render(load(&data(f)))).unwrap();
        // Same texels (the test above), same renderer: the same picture, bit for bit.
        assert_eq!(m.rmse, 0.0, "{f}: FLIP {}", m.flip_mean);
    }
    let lossy = render(load(&data("bricks_webp_lossy.glb")));
    let m = specula::compare(&want, &lossy).unwrap();
    println!(
        "lossy WebP cube vs PNG cube: FLIP mean {:.4}, RMSE {:.2e}",
        m.flip_mean, m.rmse
    );
    let r = specula::compare(
        &render(load(&data("bricks_webp_lossy_libwebp.glb"))),
        &lossy,
    )
    .unwrap();
    println!(
        "lossy WebP cube vs the cube of libwebp's decoding: FLIP mean {:.4}, RMSE {:.2e}",
        r.flip_mean, r.rmse
    );
    // Our decoding is libwebp's, texel for texel: the same picture.
    assert_eq!(r.rmse, 0.0, "FLIP {}", r.flip_mean);
    // Measured FLIP mean 0.0321, RMSE 5.6e-2 at 128x96: the codec's loss (the texel
    // differences above), against the PNG render, which is deterministic (noise 0).
    assert!(m.flip_mean < 0.045, "FLIP mean {}", m.flip_mean);
}

#[test]
fn external_webp_and_ktx2_files_are_read_by_uri() {
    // The lossless WebP and the KTX2 model as a .gltf with its images beside it: a WebP
    // named by its file name only (no mimeType), a KTX2 behind a percent-encoded URI.
    let d = temp_dir("texture_formats_uri");
    let webp = std::fs::read(data("bricks_webp_lossless.glb")).unwrap();
    let ktx = std::fs::read(data("bricks_ktx2.glb")).unwrap();
    std::fs::write(d.join("base.webp"), image_bytes(&webp, 0)).unwrap();
    std::fs::write(d.join("mr map.ktx2"), image_bytes(&ktx, 1)).unwrap();
    std::fs::write(d.join("normal.ktx2"), image_bytes(&ktx, 2)).unwrap();
    let mut doc = serde_json::Value::Null;
    glb_edit(&webp, |j, bin| {
        std::fs::write(d.join("cube.bin"), &bin[..]).unwrap();
        j["buffers"][0]["uri"] = json!("cube.bin");
        j["images"] = json!([
            {"uri": "base.webp"},
            {"uri": "mr%20map.ktx2", "mimeType": "image/ktx2"},
            {"uri": "normal.ktx2"}
        ]);
        j["textures"][1]["extensions"] = json!({"KHR_texture_basisu": {"source": 1}});
        j["textures"][2]["extensions"] = json!({"KHR_texture_basisu": {"source": 2}});
        j["extensionsUsed"] = json!(["EXT_texture_webp", "KHR_texture_basisu"]);
        doc = j.clone();
    });
    let p = d.join("cube.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let s = load(&p);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert!(maps(&s) == maps(&load(&data("bricks_png.glb"))));
}

#[test]
fn refused_ktx2_formats_fall_back_on_the_core_image() {
    // The KTX2 model with its base colour re-labelled BC7 (refused) and the PNG base
    // colour added as the texture's core source: the PNG is read, with one warning.
    let ktx = std::fs::read(data("bricks_ktx2.glb")).unwrap();
    let png = image_bytes(&std::fs::read(data("bricks_png.glb")).unwrap(), 0);
    let bytes = glb_edit(&ktx, |j, bin| {
        let o = image_offset(j, 0);
        bin[o + 12..o + 16].copy_from_slice(&146u32.to_le_bytes());
        let at = bin.len();
        bin.extend_from_slice(&png);
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        j["buffers"][0]["byteLength"] = json!(bin.len());
        let views = j["bufferViews"].as_array_mut().unwrap();
        views.push(json!({"buffer": 0, "byteOffset": at, "byteLength": png.len()}));
        let view = views.len() - 1;
        let images = j["images"].as_array_mut().unwrap();
        images.push(json!({"bufferView": view, "mimeType": "image/png"}));
        let png_image = images.len() - 1;
        j["textures"][0]["source"] = json!(png_image);
    });
    let d = temp_dir("texture_formats_fallback");
    let p = d.join("fallback.glb");
    std::fs::write(&p, bytes).unwrap();
    let s = load(&p);
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    let w = &s.warnings[0];
    assert!(
        w.contains("vkFormat 146 (BC7_SRGB_BLOCK) is not supported") && w.contains("fallback"),
        "{w}"
    );
    assert!(maps(&s) == maps(&load(&data("bricks_png.glb"))));
}

#[test]
fn broken_or_refused_texture_images_are_one_line_errors_naming_the_file() {
    let webp = std::fs::read(data("bricks_webp_lossless.glb")).unwrap();
    let ktx = std::fs::read(data("bricks_ktx2.glb")).unwrap();
    let patch_ktx = |at: usize, v: u32| {
        glb_edit(&ktx, |j, bin| {
            let o = image_offset(j, 0) + at;
            bin[o..o + 4].copy_from_slice(&v.to_le_bytes());
        })
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "webp_truncated",
            glb_edit(&webp, |j, _| {
                let v = j["images"][0]["bufferView"].as_u64().unwrap() as usize;
                let l = j["bufferViews"][v]["byteLength"].as_u64().unwrap();
                j["bufferViews"][v]["byteLength"] = json!(l / 2);
            }),
            "image 0: WebP does not decode",
        ),
        (
            "webp_garbled",
            glb_edit(&webp, |j, bin| {
                let o = image_offset(j, 0);
                for b in &mut bin[o + 20..o + 60] {
                    *b ^= 0x5a;
                }
            }),
            "image 0: WebP does not decode",
        ),
        (
            "webp_source",
            glb_edit(&webp, |j, _| {
                j["textures"][1]["extensions"]["EXT_texture_webp"]["source"] = json!(9);
            }),
            "texture 1: EXT_texture_webp source 9 is not an image index (the file has 3 images)",
        ),
        (
            "ktx2_bc7",
            patch_ktx(12, 145),
            "image 0: KTX2 vkFormat 145 (BC7_UNORM_BLOCK) is not supported (supported: R8_UNORM",
        ),
        (
            "ktx2_etc1s",
            glb_edit(&patch_ktx(12, 0), |j, bin| {
                let o = image_offset(j, 0) + 44;
                bin[o..o + 4].copy_from_slice(&1u32.to_le_bytes());
            }),
            "image 0: KTX2 ETC1S (BasisLZ): the data format descriptor's colour model is Some(RGBSDA), not ETC1S",
        ),
        (
            "ktx2_uastc",
            glb_edit(&patch_ktx(12, 0), |j, bin| {
                // The data format descriptor's colour model (byte 12 of the DFD at 104).
                bin[image_offset(j, 0) + 104 + 12] = 166;
            }),
            "image 0: KTX2 UASTC with DFD channels [0, 1, 2]: one sample of RGB, RGBA, RRR, RRRG or RG",
        ),
        (
            "ktx2_zstd",
            patch_ktx(44, 2),
            "image 0: KTX2 Zstandard supercompression is not supported",
        ),
        (
            "ktx2_truncated",
            glb_edit(&ktx, |j, _| {
                let v = j["images"][0]["bufferView"].as_u64().unwrap() as usize;
                let l = j["bufferViews"][v]["byteLength"].as_u64().unwrap();
                j["bufferViews"][v]["byteLength"] = json!(l - 100);
            }),
            "image 0: not a valid KTX2 file (unexpected end of buffer)",
        ),
        (
            "ktx2_size",
            patch_ktx(20, 65),
            "image 0: KTX2 level 0 holds 12288 bytes, 65x64 with 3 channels needs 12480",
        ),
        (
            "ktx2_magic",
            patch_ktx(0, 0),
            "image 0: not a valid KTX2 file (unexpected magic numbers)",
        ),
    ];
    let d = temp_dir("texture_formats_broken");
    assert_load_errors(&d, &cases, "");
    // The CLI: exit 2, one error line naming the file, no panic.
    for name in ["webp_truncated", "ktx2_bc7"] {
        assert_cli_error(&d.join(format!("{name}.glb")), &d);
    }
    // Damage anywhere in the images never panics.
    for f in [&webp, &ktx] {
        for step in [3usize, 17, 101] {
            let bytes = glb_edit(f, |j, bin| {
                let o = image_offset(j, 0);
                let mut i = o;
                while i < bin.len().min(o + 400) {
                    bin[i] = bin[i].wrapping_add(0x37);
                    i += step;
                }
            });
            let p = d.join("damaged.glb");
            std::fs::write(&p, bytes).unwrap();
            if let Err(e) = scene::load(p.to_str().unwrap()) {
                assert!(!e.to_string().contains('\n'), "{e}");
            }
        }
    }
}

#[test]
fn real_basis_universal_ktx2_is_read_not_its_fallback() {
    // basisu 1.16.3's own files (scripts/make-test-textures), with the PNGs as core
    // fallback: the ETC1S base colour and the two UASTC maps are read, each as basisu
    // decodes it, no warning.
    let s = load(&data("bricks_basis.glb"));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let got = maps(&s);
    let png = maps(&load(&data("bricks_png.glb")));
    let etc1s = maps(&load(&data("bricks_etc1s_basisu.glb")));
    let uastc = maps(&load(&data("bricks_uastc_basisu.glb")));
    assert!(
        got[0] == etc1s[0],
        "the ETC1S base colour is not basisu's decoding"
    );
    assert!(
        got[1..] == uastc[1..],
        "the UASTC maps are not basisu's decoding"
    );
    for m in 0..3 {
        assert!(got[m] != png[m], "map {m}: the fallback PNG was read");
    }
    // Without the fallback (the extension required, no core source): the same texels.
    let bytes = glb_edit(&std::fs::read(data("bricks_basis.glb")).unwrap(), |j, _| {
        for t in j["textures"].as_array_mut().unwrap() {
            t.as_object_mut().unwrap().remove("source");
        }
        j["extensionsRequired"] = json!(["KHR_texture_basisu"]);
    });
    let d = temp_dir("texture_formats_basis");
    let p = d.join("basis_required.glb");
    std::fs::write(&p, bytes).unwrap();
    let s = load(&p);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert!(maps(&s) == got);
}

/// Decode a KTX2 file of tests/data/textures with the glTF image decoder.
fn ktx2_file(f: &str) -> gltf::image::Data {
    let b = std::fs::read(data(f)).unwrap();
    specula::internals::scene::gltf_image::decode_ktx2(&b)
        .unwrap_or_else(|e| panic!("{}", e.message()))
}

/// A PNG of tests/data/textures as 8-bit texels of `channels` channels.
fn png_file(f: &str, channels: usize) -> Vec<u8> {
    let img = image::open(data(f)).unwrap();
    match channels {
        1 => img.to_luma8().into_raw(),
        _ => img.to_rgb8().into_raw(),
    }
}

#[test]
fn etc1s_decodes_as_basisu_decodes_it() {
    // bricks_etc1s.glb: the three maps as basisu 1.16.3 ETC1S (KHR_texture_basisu
    // required, no core source); bricks_etc1s_basisu.glb: PNGs of basisu's own decoding of
    // those files (`basisu -unpack`, its ETC1 transcode: the ETC1S blocks as they are).
    let s = load(&data("bricks_etc1s.glb"));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let got = maps(&s);
    let basisu = maps(&load(&data("bricks_etc1s_basisu.glb")));
    let png = maps(&load(&data("bricks_png.glb")));
    for m in 0..3 {
        let (codec, codec_max) = diff(&got[m], &png[m]);
        println!("ETC1S map {m}: vs PNG mean {codec:.5} max {codec_max:.4}");
        assert!(
            got[m] == basisu[m],
            "map {m} differs from basisu's decoding"
        );
        assert!(got[m] != png[m], "map {m}: the ETC1S image was not used");
        // Measured: the codec's own loss (basisu's default ETC1S quality), see
        // docs/textures-compressed.md; only holds the script's encoder settings.
        assert!(codec < ETC1S_CODEC, "map {m}: mean {codec} from the PNG");
    }
    // RGB + alpha (two slices), 61x37 (partial blocks on the right and bottom edges).
    let d = ktx2_file("odd_alpha_etc1s.ktx2");
    assert_eq!(
        (d.width, d.height, d.format),
        (61, 37, gltf::image::Format::R8G8B8A8)
    );
    let rgb: Vec<u8> = d
        .pixels
        .chunks(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    assert!(
        rgb == png_file("odd_alpha_etc1s_basisu_rgb.png", 3),
        "RGB differs from basisu's"
    );
    // basisu -unpack writes no plain decoding of the alpha slice; its BC3 transcode of the
    // alpha (a BC4 block fitted to the ETC1S alpha) is the closest: measured max 1.
    let a = png_file("odd_alpha_etc1s_basisu_bc3_a.png", 1);
    let max = d
        .pixels
        .chunks(4)
        .zip(&a)
        .map(|(p, &q)| p[3].abs_diff(q))
        .max()
        .unwrap();
    println!("ETC1S alpha vs basisu's BC3 alpha: max {max}");
    assert!(max <= 1, "alpha differs from basisu's BC3 alpha by {max}");
}

/// Bound on the mean texel difference of the ETC1S maps from the PNG (linear units):
/// measured 0.0438 (base colour), 0.0340 (metallic-roughness), 0.0660 (normal), max
/// 0.417 / 0.129 / 0.251 (2026-12-18, basisu 1.16.3 default ETC1S quality): the codec's
/// loss, held loosely; the decoder itself is held exactly by basisu's decoding.
const ETC1S_CODEC: f32 = 0.08;

#[test]
fn etc1s_model_renders_like_the_png_original() {
    assert_renders_like("bricks_etc1s.glb", "bricks_etc1s_basisu.glb", ETC1S_FLIP);
}

/// FLIP bound of the ETC1S cube against the PNG cube (128x96, deterministic: noise 0):
/// measured FLIP mean 0.0519, RMSE 1.06e-1 (2026-12-18), the codec's loss.
const ETC1S_FLIP: f64 = 0.065;

#[test]
fn broken_etc1s_payloads_are_one_line_errors_naming_the_file() {
    let glb = std::fs::read(data("bricks_etc1s.glb")).unwrap();
    // Offsets in image 0's KTX2: the supercompression global data (sgd) and level 0.
    let u64_at = |b: &[u8], o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap()) as usize;
    let u32_at = |b: &[u8], o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize;
    let edit = |f: &dyn Fn(&mut [u8], usize, usize)| {
        glb_edit(&glb, |j, bin| {
            let o = image_offset(j, 0);
            let sgd = o + u64_at(bin, o + 64);
            f(&mut bin[..], o, sgd);
        })
    };
    // A Huffman table with 5 symbols and 21 code-length codes all of length 1: over-subscribed.
    let mut bad_table = vec![0u8; 12];
    let mut bit = 0;
    let mut put = |v: u32, n: u32| {
        for k in 0..n {
            if v >> k & 1 == 1 {
                bad_table[bit / 8] |= 1 << (bit % 8);
            }
            bit += 1;
        }
    };
    put(5, 14);
    put(21, 5);
    for _ in 0..21 {
        put(1, 3);
    }
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "etc1s_global_truncated",
            edit(&|b, o, _| {
                let l = u64_at(b, o + 72) as u64 - 10;
                b[o + 72..o + 80].copy_from_slice(&l.to_le_bytes());
            }),
            "KTX2 ETC1S (BasisLZ): BasisLZ global data is",
        ),
        (
            "etc1s_endpoint_count",
            edit(&|b, _, sgd| b[sgd..sgd + 2].copy_from_slice(&60000u16.to_le_bytes())),
            "KTX2 ETC1S (BasisLZ): the endpoint codebook is truncated",
        ),
        (
            "etc1s_selector_count",
            edit(&|b, _, sgd| b[sgd + 2..sgd + 4].copy_from_slice(&2u16.to_le_bytes())),
            "KTX2 ETC1S (BasisLZ): a block's selector",
        ),
        (
            "etc1s_huffman_table",
            edit(&|b, _, sgd| {
                let t = sgd + 40 + u32_at(b, sgd + 4) + u32_at(b, sgd + 8);
                b[t..t + bad_table.len()].copy_from_slice(&bad_table);
            }),
            "KTX2 ETC1S (BasisLZ): a Huffman table's code lengths are over-subscribed",
        ),
        (
            "etc1s_no_code_lengths",
            edit(&|b, _, sgd| b[sgd + 40..sgd + 44].fill(0)),
            "KTX2 ETC1S (BasisLZ): a Huffman table has 0 code-length codes",
        ),
        (
            "etc1s_slice_outside",
            edit(&|b, _, sgd| b[sgd + 24..sgd + 28].copy_from_slice(&100000u32.to_le_bytes())),
            "KTX2 ETC1S (BasisLZ): the RGB slice (offset 100000",
        ),
        (
            "etc1s_slice_truncated",
            edit(&|b, _, sgd| b[sgd + 28..sgd + 32].copy_from_slice(&2u32.to_le_bytes())),
            "KTX2 ETC1S (BasisLZ): an ETC1S slice is truncated",
        ),
    ];
    let d = temp_dir("texture_formats_etc1s_broken");
    assert_load_errors(&d, &cases, "image 0: ");
    assert_cli_error(&d.join("etc1s_huffman_table.glb"), &d);
    // Damage anywhere in the global data and the slice never panics.
    for step in [3usize, 7, 17, 101] {
        for start in [0usize, 40, 200] {
            let bytes = edit(&|b, _, sgd| {
                let mut i = sgd + start;
                while i < b.len().min(sgd + start + 600) {
                    b[i] = b[i].wrapping_add(0x37);
                    i += step;
                }
            });
            let p = d.join("damaged.glb");
            std::fs::write(&p, bytes).unwrap();
            if let Err(e) = scene::load(p.to_str().unwrap()) {
                assert!(!e.to_string().contains('\n'), "{e}");
            }
        }
    }
}

/// RGBA8 texels of a PNG of tests/data/textures.
fn png_rgba(f: &str) -> Vec<u8> {
    image::open(data(f)).unwrap().to_rgba8().into_raw()
}

#[test]
fn uastc_decodes_as_basisu_decodes_it() {
    // bricks_uastc.glb: the three maps as basisu 1.16.3 UASTC with Zstandard
    // (KHR_texture_basisu required, no core source); bricks_uastc_basisu.glb: PNGs of
    // basisu's own decoding of those files (`basisu -unpack`, its ASTC transcode: lossless
    // for UASTC, decoded by basisu's ASTC decoder).
    let s = load(&data("bricks_uastc.glb"));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let got = maps(&s);
    let basisu = maps(&load(&data("bricks_uastc_basisu.glb")));
    let png = maps(&load(&data("bricks_png.glb")));
    for m in 0..3 {
        let (codec, codec_max) = diff(&got[m], &png[m]);
        println!("UASTC map {m}: vs PNG mean {codec:.5} max {codec_max:.4}");
        assert!(
            got[m] == basisu[m],
            "map {m} differs from basisu's decoding"
        );
        assert!(got[m] != png[m], "map {m}: the UASTC image was not used");
        // Measured: the codec's own loss (basisu's default UASTC level), see UASTC_CODEC.
        assert!(codec < UASTC_CODEC, "map {m}: mean {codec} from the PNG");
    }
    // RGBA, 61x37 (partial blocks on the right and bottom edges), with Zstandard and
    // without: the same blocks, basisu's decoding texel for texel, alpha included.
    let want = png_rgba("odd_alpha_uastc_basisu.png");
    for f in ["odd_alpha_uastc.ktx2", "odd_alpha_uastc_raw.ktx2"] {
        let d = ktx2_file(f);
        assert_eq!(
            (d.width, d.height, d.format),
            (61, 37, gltf::image::Format::R8G8B8A8),
            "{f}"
        );
        let max = d
            .pixels
            .iter()
            .zip(&want)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(
            d.pixels == want,
            "{f}: differs from basisu's by up to {max}"
        );
        assert!(d.pixels.chunks(4).any(|p| p[3] < 128), "{f}: no alpha");
    }
}

/// Bound on the mean texel difference of the UASTC maps from the PNG (linear units):
/// measured 0.00126 (base colour), 0.00090 (metallic-roughness), 0.01113 (normal), max
/// 0.0141 / 0.0118 / 0.0902 (2026-12-25, basisu 1.16.3 default UASTC level): the codec's
/// loss, held loosely; the decoder itself is held exactly by basisu's decoding.
const UASTC_CODEC: f32 = 0.02;

#[test]
fn uastc_model_renders_like_the_png_original() {
    assert_renders_like("bricks_uastc.glb", "bricks_uastc_basisu.glb", UASTC_FLIP);
}

/// FLIP bound of the UASTC cube against the PNG cube (128x96, deterministic: noise 0):
/// measured FLIP mean 0.0079, RMSE 7.73e-3 (2026-12-25), the codec's loss.
const UASTC_FLIP: f64 = 0.012;

#[test]
fn basisu_crate_decodes_etc1s_as_our_transcoder() {
    // The `basisu` crate (which reads UASTC here) also transcodes ETC1S; its RGBA32 output
    // for the committed ETC1S files equals our own transcoder's, alpha slice included (for
    // which basisu -unpack writes no plain decoding, so this is the exact check of it).
    use basisu::{DecodeFlags, TargetFormat, Transcoder};
    let glb = std::fs::read(data("bricks_etc1s.glb")).unwrap();
    let mut files: Vec<(String, Vec<u8>)> = (0..3)
        .map(|i| (format!("bricks_etc1s.glb image {i}"), image_bytes(&glb, i)))
        .collect();
    files.push((
        "odd_alpha_etc1s.ktx2".into(),
        std::fs::read(data("odd_alpha_etc1s.ktx2")).unwrap(),
    ));
    for (name, bytes) in &files {
        let ours = specula::internals::scene::gltf_image::decode_ktx2(bytes)
            .unwrap_or_else(|e| panic!("{name}: {}", e.message()));
        let theirs = Transcoder::new(bytes)
            .unwrap()
            .transcode(0, TargetFormat::Rgba32, DecodeFlags::NONE)
            .unwrap();
        let ch = ours.pixels.len() / (ours.width * ours.height) as usize;
        let theirs: Vec<u8> = theirs.chunks(4).flat_map(|p| p[..ch].to_vec()).collect();
        let max = ours
            .pixels
            .iter()
            .zip(&theirs)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(
            ours.pixels == theirs,
            "{name}: {ch} channels, differs from the basisu crate's by up to {max}"
        );
    }
}

/// A GLB whose image `i` is `bytes` (appended to the BIN chunk with a buffer view of its
/// own), the rest as `glb` has it.
fn with_image(glb: &[u8], i: usize, bytes: &[u8]) -> Vec<u8> {
    glb_edit(glb, |j, bin| {
        let at = bin.len();
        bin.extend_from_slice(bytes);
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        j["buffers"][0]["byteLength"] = json!(bin.len());
        let views = j["bufferViews"].as_array_mut().unwrap();
        views.push(json!({"buffer": 0, "byteOffset": at, "byteLength": bytes.len()}));
        j["images"][i]["bufferView"] = json!(views.len() - 1);
    })
}

#[test]
fn broken_uastc_payloads_are_one_line_errors_naming_the_file() {
    let glb = std::fs::read(data("bricks_uastc.glb")).unwrap();
    let zstd = image_bytes(&glb, 0);
    let raw = std::fs::read(data("odd_alpha_uastc_raw.ktx2")).unwrap();
    let u64_at = |b: &[u8], o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap()) as usize;
    let u32_at = |b: &[u8], o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize;
    // A KTX2 file edited: `f` gets the bytes, level 0's offset and the DFD's offset.
    let edit = |k: &[u8], f: &dyn Fn(&mut Vec<u8>, usize, usize)| {
        let mut k = k.to_vec();
        let (level, dfd) = (u64_at(&k, 80), u32_at(&k, 48));
        f(&mut k, level, dfd);
        with_image(&glb, 0, &k)
    };
    let set64 = |k: &mut Vec<u8>, o: usize, v: u64| k[o..o + 8].copy_from_slice(&v.to_le_bytes());
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "uastc_zstd_length",
            edit(&zstd, &|k, _, _| set64(k, 96, 4112)),
            "KTX2 UASTC: level 0's uncompressed length is 4112 bytes, 64x64 in 4x4 blocks of 16 bytes needs 4096",
        ),
        (
            "uastc_zstd_magic",
            edit(&zstd, &|k, l, _| k[l..l + 4].fill(0)),
            "KTX2 UASTC: its Zstandard data does not inflate: ",
        ),
        (
            "uastc_zstd_short",
            edit(&zstd, &|k, _, _| {
                let n = u64_at(k, 88) as u64;
                set64(k, 88, n / 2)
            }),
            "KTX2 UASTC: its Zstandard data inflates to fewer than the 4096 bytes its level index says (",
        ),
        (
            "uastc_raw_truncated",
            edit(&raw, &|k, _, _| set64(k, 88, 2544)),
            "KTX2 UASTC: level 0 holds 2544 bytes, 61x37 in 4x4 blocks of 16 bytes needs 2560",
        ),
        (
            "uastc_raw_bad_block",
            // 0x47 in every byte: a mode basisu's UASTC decoder refuses (found by trying
            // the 256 fills; 13 of them are refused).
            edit(&raw, &|k, l, _| k[l + 16 * 21..l + 16 * 22].fill(0x47)),
            "KTX2 UASTC: UASTC block 21 (x 20, y 4) is not a valid UASTC block",
        ),
        (
            "uastc_zlib",
            edit(&raw, &|k, _, _| {
                k[44..48].copy_from_slice(&3u32.to_le_bytes())
            }),
            "KTX2 UASTC with supercompression scheme 3 (ZLIB) is not supported",
        ),
        (
            "uastc_channels",
            edit(&raw, &|k, _, d| k[d + 28 + 3] = 7),
            "KTX2 UASTC with DFD channels [7]: one sample of RGB, RGBA, RRR, RRRG or RG",
        ),
    ];
    let d = temp_dir("texture_formats_uastc_broken");
    assert_load_errors(&d, &cases, "image 0: ");
    assert_cli_error(&d.join("uastc_raw_bad_block.glb"), &d);
    // Damage anywhere, header and payload, Zstandard or not, never panics; some of it
    // decodes (a changed block that is still a valid one), the rest is one line.
    let (mut loaded, mut failed) = (0, 0);
    for k in [&zstd, &raw] {
        for step in [3usize, 7, 17, 101] {
            for start in [0usize, 40, 80, u64_at(k, 80)] {
                let bytes = edit(k, &|b, _, _| {
                    let mut i = start;
                    while i < b.len().min(start + 600) {
                        b[i] = b[i].wrapping_add(0x37);
                        i += step;
                    }
                });
                let p = d.join("damaged.glb");
                std::fs::write(&p, bytes).unwrap();
                match scene::load(p.to_str().unwrap()) {
                    Ok(_) => loaded += 1,
                    Err(e) => {
                        failed += 1;
                        assert!(!e.to_string().contains('\n'), "{e}");
                    }
                }
            }
        }
    }
    println!("damaged UASTC files: {loaded} loaded, {failed} one-line errors");
    assert!(failed > 0);
}

/// Each case `(name, GLB bytes, wanted text)` written to `d` and loaded: an error of one
/// line naming the file and containing `prefix` + the wanted text.
fn assert_load_errors(d: &Path, cases: &[(&str, Vec<u8>, &str)], prefix: &str) {
    for (name, bytes, want) in cases {
        let p = d.join(format!("{name}.glb"));
        std::fs::write(&p, bytes).unwrap();
        let e = match scene::load(p.to_str().unwrap()) {
            Ok(_) => panic!("{name} loaded but should not"),
            Err(e) => e.to_string(),
        };
        println!("{name}: {e}");
        assert!(e.contains(&*p.to_string_lossy()), "{name}: {e}");
        assert!(e.contains(&format!("{prefix}{want}")), "{name}: {e}");
        assert!(!e.contains('\n'), "{name}: {e}");
    }
}

/// `specula render p`: exit 2, one error line naming the file, no panic.
fn assert_cli_error(p: &Path, d: &Path) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(["render", p.to_str().unwrap(), "-o"])
        .arg(d.join("out.png"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}: {err}", p.display());
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(lines.len(), 1, "{}: {err}", p.display());
    assert!(lines[0].contains(&*p.to_string_lossy()), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// The 128x96 render of `model` against the PNG original's (deterministic: noise 0) and
/// against `reference`'s (basisu's decoding of the same files): the latter must be the
/// same picture, the former within `flip` (the codec's loss).
fn assert_renders_like(model: &str, reference: &str, flip: f64) {
    let want = render(load(&data("bricks_png.glb")));
    let got = render(load(&data(model)));
    let m = specula::compare(&want, &got).unwrap();
    println!(
        "{model} cube vs PNG cube: FLIP mean {:.4}, RMSE {:.2e}",
        m.flip_mean, m.rmse
    );
    let r = specula::compare(&render(load(&data(reference))), &got).unwrap();
    // Same texels as basisu's decoding: the same picture.
    assert_eq!(r.rmse, 0.0, "{model}: FLIP {}", r.flip_mean);
    assert!(m.flip_mean < flip, "{model}: FLIP mean {}", m.flip_mean);
}
