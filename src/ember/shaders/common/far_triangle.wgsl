// A full-screen triangle on the far plane (reversed Z: depth 0), for what is
// drawn where the depth still holds the clear value: the sky, and its motion.
// Pipelines test depth "equal", so covered pixels run no fragment shader.

struct FarOut {
    @builtin(position) @invariant position: vec4f,
    @location(0) ndc: vec2f,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> FarOut {
    let p = vec2f(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    var out: FarOut;
    out.position = vec4f(p, 0.0, 1.0);
    out.ndc = p;
    return out;
}
