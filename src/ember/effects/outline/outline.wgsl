// Depth and normal outline (ember.effects.outline): image-space lines at
// discontinuities of the depth and normal buffers, after T. Saito and
// T. Takahashi, "Comprehensible Rendering of 3-D Shapes", SIGGRAPH 1990
// (edges from a G-buffer's depth), and P. Decaudin, "Cartoon-Looking
// Rendering of 3D-Scenes", INRIA research report 2919, 1996 (edges where the
// depth or the normal buffer is discontinuous).
//
// Each pixel p is compared with its four neighbours q at +-thickness pixels
// along x and y (clamped at the image's edges). A pair is an edge when
//   - q is sky and p is not (the sky counts as infinitely far), or
//   - q is farther by more than depth_threshold of p's distance
//       (d_q - d_p > depth_threshold * d_p, d the view distance), or
//   - p is not farther than q and the normals differ: 1 - dot > normal_threshold.
// Only the nearer pixel of a pair is drawn, so a silhouette is `thickness`
// pixels wide, on the object, and a crease about as wide. Edge pixels go
// `opacity` of the way to `color`.

const OFFSETS = array<vec2i, 4>(vec2i(1, 0), vec2i(-1, 0), vec2i(0, 1), vec2i(0, -1));

fn unit_normal(p: vec2i) -> vec3f {
    let n = load_normal(p).xyz;
    let len = length(n);
    return select(vec3f(0.0), n / len, len > 0.0);
}

fn is_edge(p: vec2i) -> bool {
    if (load_depth(p) <= 0.0) {
        return false;  // the sky is never outlined
    }
    let dp = linear_depth(p);
    let np = unit_normal(p);
    let t = params.thickness;
    for (var k = 0; k < 4; k++) {
        let q = p + OFFSETS[k] * t;
        if (load_depth(q) <= 0.0) {
            return true;
        }
        let dq = linear_depth(q);
        if (dq - dp > params.depth_threshold * dp) {
            return true;
        }
        if (dp <= dq && 1.0 - dot(np, unit_normal(q)) > params.normal_threshold) {
            return true;
        }
    }
    return false;
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let c = load_color(p);
    let k = select(0.0, params.opacity, is_edge(p));
    return vec4f(mix(c.rgb, params.color, k), c.a);
}
