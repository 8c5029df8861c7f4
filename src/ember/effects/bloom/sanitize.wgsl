// Bloom input sanitation: NaN and Inf become 0 and are counted, so that one bad
// pixel cannot spread through the blur. Tested on the float bits (exponent all
// ones) because WGSL lets compilers assume floats are finite and fold `x != x`.
// Finite values beyond the working format's range are clamped so they stay
// finite in the working textures.

@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var dst: texture_storage_2d<{{FORMAT}}, write>;
@group(0) @binding(2) var<storage, read_write> counter: array<atomic<u32>>;

const HALF_MAX = {{LIMIT}};

@compute @workgroup_size(8, 8)
fn cs_sanitize(@builtin(global_invocation_id) gid: vec3u) {
    let size = textureDimensions(src);
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let c = textureLoad(src, vec2i(gid.xy), 0);
    let bad = (bitcast<vec4u>(c) & vec4u(0x7f800000u)) == vec4u(0x7f800000u);
    if (any(bad)) {
        atomicAdd(&counter[0], 1u);
    }
    let safe = clamp(select(c, vec4f(0.0), bad), vec4f(-HALF_MAX), vec4f(HALF_MAX));
    textureStore(dst, vec2i(gid.xy), safe);
}
