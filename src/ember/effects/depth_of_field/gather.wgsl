// Depth of field, pass 5 (half resolution): the gather, both fields at once.
//
// Scatter as gather: every pixel q of the half-resolution image spreads its
// colour over a disk of its own CoC radius r_q with energy 1 / (pi r_q^2); a
// pixel p collects, over a golden-angle spiral of samples filling a disk of
// radius R (its own far radius, or the dilated near radius when larger), the
// samples whose disk reaches it: coverage saturate(r_q - |q - p| + 0.5).
//
// Far field (q behind the focus): a weighted mean, each sample's reach
// limited to p's own far radius, so that a farther background does not
// spread over a nearer (or sharp) surface in front of it. Written
// premultiplied by 1 where any far sample reached p, by 0 elsewhere.
// Near field (q in front of the focus): the same weights, further scaled by
// how blurred q is (blur_amount); its alpha is the energy that reaches p,
// sum(coverage / r_q^2), over what the same spiral sums to inside a uniform
// foreground of radius R, sum(saturate(R - |q - p| + 0.5) / R^2): exactly 1
// inside a foreground, falling off across its blurred silhouette. Written
// premultiplied by that alpha.
// The spiral (sample i of n at radius R sqrt((i + 0.5) / n), angle i times
// the golden angle) covers the disk evenly for any sample count.
#include "common.wgsl"

@group(0) @binding(0) var<uniform> params: DofParams;
@group(0) @binding(1) var half_tex: texture_2d<f32>;
@group(0) @binding(2) var near_radius_tex: texture_2d<f32>;
@group(0) @binding(3) var far_out: texture_storage_2d<rgba16float, write>;
@group(0) @binding(4) var near_out: texture_storage_2d<rgba16float, write>;

const GOLDEN_ANGLE: f32 = 2.39996323;

@compute @workgroup_size(8, 8)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = vec2i(params.image.zw);
    let p = vec2i(id.xy);
    if any(p >= size) {
        return;
    }
    let center = textureLoad(half_tex, p, 0);
    let r_center = half_radius(max(center.a, 0.0));
    let r_near = textureLoad(near_radius_tex, p, 0).r;
    let radius = min(max(r_center, r_near), params.gather.y);
    if radius < 0.25 {
        // Under a pixel of blur everywhere around: nothing to gather.
        let far_a = select(0.0, 1.0, center.a > 0.0);
        textureStore(far_out, p, vec4f(center.rgb * far_a, far_a));
        textureStore(near_out, p, vec4f(0.0));
        return;
    }
    let disk = max(radius, 0.5);
    let n = i32(params.gather.x);
    var far_sum = vec3f(0.0);
    var far_w = 0.0;
    var near_sum = vec3f(0.0);
    var near_w = 0.0;
    var full = 0.0;
    for (var i = -1; i < n; i++) {
        var off = vec2i(0);
        if i >= 0 {
            let rho = disk * sqrt((f32(i) + 0.5) / f32(n));
            let theta = f32(i) * GOLDEN_ANGLE;
            off = vec2i(round(rho * vec2f(cos(theta), sin(theta))));
        }
        let s = textureLoad(half_tex, clamp(p + off, vec2i(0), size - 1), 0);
        let d = length(vec2f(off));
        let r = half_radius(s.a);
        full += saturate(disk - d + 0.5) / (disk * disk);
        let energy = 1.0 / max(r * r, 0.25);
        if s.a > 0.0 {
            let w = saturate(min(r, r_center) - d + 0.5) * energy;
            far_sum += s.rgb * w;
            far_w += w;
        } else {
            let w = saturate(r - d + 0.5) * blur_amount(s.a) * energy;
            near_sum += s.rgb * w;
            near_w += w;
        }
    }
    var far = vec4f(0.0);
    if far_w > 0.0 {
        far = vec4f(far_sum / far_w, 1.0);
    }
    var near = vec4f(0.0);
    if near_w > 0.0 {
        let alpha = min(near_w / full, 1.0);
        near = vec4f(near_sum / near_w * alpha, alpha);
    }
    textureStore(far_out, p, far);
    textureStore(near_out, p, near);
}
