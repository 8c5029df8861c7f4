// Film grain (ember.effects.film_grain): zero-mean monochrome noise added to
// the colour, scaled by `intensity` and a luminance response that peaks at
// `midtone` and fades to 0 at black and white.
//
// Noise: the PCG hash of M. Jarzynski and M. Olano, "Hash Functions for GPU
// Rendering", Journal of Computer Graphics Techniques 9(3), 2020, nested over
// (x, y, frame index) as that paper does for several inputs. Its top 24 bits
// give a uniform variate in [0, 1), centred and scaled to unit variance. The
// hash is read on a lattice `size` pixels apart and interpolated with
// smoothstep weights, divided by the root of their sum of squares so that the
// variance stays 1 between lattice points.

fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// Unit-variance, zero-mean noise at lattice point `i` for hash seed `s`
// (already hashed).
fn grain_at(i: vec2i, s: u32) -> f32 {
    let u = bitcast<vec2u>(i);
    let h = pcg_hash(u.x + pcg_hash(u.y + s));
    let r = f32(h >> 8u) * (1.0 / 16777216.0);
    return (r - 0.5) * sqrt(12.0);
}

fn grain(pixel_center: vec2f, size: f32, seed: u32) -> f32 {
    let q = pixel_center / size - 0.5;
    let i0 = floor(q);
    let f = q - i0;
    let s = f * f * (3.0 - 2.0 * f);
    let i = vec2i(i0);
    let w00 = (1.0 - s.x) * (1.0 - s.y);
    let w10 = s.x * (1.0 - s.y);
    let w01 = (1.0 - s.x) * s.y;
    let w11 = s.x * s.y;
    let total = w00 * grain_at(i, seed) + w10 * grain_at(i + vec2i(1, 0), seed)
              + w01 * grain_at(i + vec2i(0, 1), seed)
              + w11 * grain_at(i + vec2i(1, 1), seed);
    let norm = w00 * w00 + w10 * w10 + w01 * w01 + w11 * w11;
    return total / sqrt(norm);
}

// 1 at `midtone`, 0 at black and white: (1 - d^2)^response, d the distance
// from the midtone as a fraction of the way to black (below) or white (above).
fn grain_response(lum: f32) -> f32 {
    let l = clamp(lum, 0.0, 1.0);
    let m = params.midtone;
    let d = select((l - m) / (1.0 - m), (l - m) / m, l < m);
    return pow(max(1.0 - d * d, 1e-30), params.response);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = load_color(vec2i(in.position.xy));
    let frame_index = select(0u, frame.counts.z, params.animated != 0u);
    let n = grain(in.position.xy, params.size, pcg_hash(frame_index));
    let amp = params.intensity * grain_response(luminance(c.rgb));
    return vec4f(c.rgb + amp * n, c.a);
}
