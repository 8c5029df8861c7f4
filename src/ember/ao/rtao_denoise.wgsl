// The ray-traced AO's blur after accumulation: the shared depth- and
// normal-aware Gaussian of denoise.wgsl (its weights and parameters), with
// the width following each texel's history. A texel averaging n frames has
// 1/n of one frame's noise variance; its sigma is the shared one times
// n^(-1/3), so that a fresh (or disoccluded) texel is blurred as one frame
// of a non-accumulating method is and a converged one far less: the blurred
// noise (variance about 1 / (n sigma^2), n^(-1/3)) and the blur's bias on
// curved AO (about sigma^2, n^(-2/3)) both keep falling as frames come,
// keeping detail (creases, normal-mapped relief) a fixed blur would smear.
// (With 1/sqrt(n) the blurred noise stops falling; measured on a corner.)
//
// Input and the horizontal pass's output: r the AO, g the frames averaged.
#include "denoise.wgsl"

const SIGMA_POWER: f32 = -1.0 / 3.0;

@fragment
fn fs_blur_accumulated(in: FullscreenOut) -> @location(0) vec4f {
    let t = vec2i(in.position.xy);
    let dims = vec2i(textureDimensions(ao_in));
    let c = ao_texel_to_full(t);
    let d0 = ao_load_depth(c);
    let centre = textureLoad(ao_in, t, 0);
    if (ao_is_sky(d0)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let z0 = ao_view_z(d0);
    let n0 = ao_world_normal(c);
    let step = vec2i(params.blur.xy);
    let sigma = params.blur.w * pow(max(centre.g, 1.0), SIGMA_POWER);
    let inv2s2 = 0.5 / (sigma * sigma);
    var sum = centre.r;
    var weight = 1.0;
    for (var i = -RADIUS; i <= RADIUS; i++) {
        let q = clamp(t + step * i, vec2i(0), dims - 1);
        let pq = ao_texel_to_full(q);
        let dq = ao_load_depth(pq);
        let w = exp(-f32(i * i) * inv2s2) * edge_weight(z0, n0, pq)
            * select(1.0, 0.0, ao_is_sky(dq) || i == 0);
        sum += w * textureLoad(ao_in, q, 0).r;
        weight += w;
    }
    return vec4f(sum / weight, centre.g, 0.0, 1.0);
}
