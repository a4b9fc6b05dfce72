// pbr_indexed.wgsl — appended to pbr.wgsl, with `enable primitive_index;` put before both
// (gpu::pack::INDEXED_SHADER), when the adapter has PRIMITIVE_INDEX: the fragment
// entry points of indexed draws. The vertex stage (vs_indexed, vs_textured_indexed) passed
// the draw's first triangle id; the primitive index counts the draw's triangles from 0, so
// their sum is the global triangle id the de-indexed vertices carried.

@fragment
fn fs_indexed(in: VertexOut, @builtin(front_facing) front: bool,
    @builtin(primitive_index) prim: u32) -> FragmentOut {
    var v = in;
    v.triangle = in.triangle + prim;
    return shade_geometry(v, front);
}

@fragment
fn fs_textured_indexed(in: TexVertexOut, @builtin(front_facing) front: bool,
    @builtin(primitive_index) prim: u32) -> FragmentOut {
    var v = in;
    v.triangle = in.triangle + prim;
    return shade_textured(v, front);
}
