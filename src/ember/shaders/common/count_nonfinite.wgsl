// Counts the pixels of the lit scene colour that hold NaN or Inf in any
// channel. Tested on the float bits (exponent all ones), as bloom's
// sanitize.wgsl does, because WGSL lets compilers assume floats are finite and
// fold `x != x`.

@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var<storage, read_write> counter: array<atomic<u32>>;

@compute @workgroup_size(8, 8)
fn cs_main(@builtin(global_invocation_id) gid: vec3u) {
    let size = textureDimensions(src);
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let c = textureLoad(src, vec2i(gid.xy), 0);
    if (any((bitcast<vec4u>(c) & vec4u(0x7f800000u)) == vec4u(0x7f800000u))) {
        atomicAdd(&counter[0], 1u);
    }
}
