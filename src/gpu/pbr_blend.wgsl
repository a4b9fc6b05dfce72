// pbr_blend.wgsl — appended to pbr.wgsl, with `enable dual_source_blending;` put before
// both (gpu::pack::BLEND_SHADER), when the adapter has DUAL_SOURCE_BLENDING: the fragment
// entry points of the blend pass (alpha-blended and transmissive materials, drawn after the
// opaque pass back to front; gpu::pack::blend_draws).
//
// Each fragment writes two colours for one target, and the pipeline blends them as
// C ← src0 + src1 · C (factors One and Src1): src0 = α·S, src1 = α·T + (1 − α), which is
// shade::blend::composite_tile's "over", α·S + (1 − α)·C, with the transmitted α·T·C of a
// transmissive surface added (T = 0 elsewhere, so src1 = 1 − α).

struct BlendOut {
    @location(0) @blend_src(0) radiance: vec4<f32>,
    @location(0) @blend_src(1) keep: vec4<f32>,
}

fn blend_out(s: Shaded) -> BlendOut {
    // Fragments of alpha ≤ 0 (or NaN) are not kept (raster::blend::collect_tile).
    if !(s.alpha > 0.0) {
        discard;
    }
    var out: BlendOut;
    out.radiance = vec4<f32>(s.radiance * s.alpha, 0.0);
    out.keep = vec4<f32>(s.transmit * s.alpha + vec3<f32>(1.0 - s.alpha), 1.0);
    return out;
}

@fragment
fn fs_blend(in: VertexOut, @builtin(front_facing) front: bool) -> BlendOut {
    return blend_out(shade_plain(in, front));
}

@fragment
fn fs_textured_blend(in: TexVertexOut, @builtin(front_facing) front: bool) -> BlendOut {
    return blend_out(shade_textured_point(in, front));
}
