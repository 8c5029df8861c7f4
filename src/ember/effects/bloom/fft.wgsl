// One radix-2 FFT per workgroup over a line (row or column) of an RGB complex
// image held in a storage buffer: the iterative Cooley-Tukey algorithm
// (J. W. Cooley, J. W. Tukey, "An Algorithm for the Machine Calculation of
// Complex Fourier Series", 1965) on a bit-reversed copy of the line in
// workgroup memory, one channel at a time, log2(N) barrier-separated stages.
// The inverse transform uses the conjugate twiddles and is left unscaled; the
// 1 / (width * height) factor is folded into the kernel spectrum.

struct C3 {
    r: vec2f,
    g: vec2f,
    b: vec2f,
};

@group(0) @binding(0) var<storage, read_write> data: array<C3>;
// twiddles[j] = exp(-2 pi i j / N), j < N / 2: a table, because sin and cos per
// butterfly dominate the cost on software rasterizers.
@group(0) @binding(1) var<storage, read> twiddles: array<vec2f>;

const N: u32 = {{N}}u;
const LOG2N: u32 = {{LOG2N}}u;
const STRIDE: u32 = {{STRIDE}}u;        // elements between neighbours of a line
const LINE_STRIDE: u32 = {{LINE_STRIDE}}u;  // elements between lines
const WG: u32 = {{WG}}u;
const SIGN: f32 = {{SIGN}};             // -1 forward, +1 inverse

fn cmul(a: vec2f, b: vec2f) -> vec2f {
    return vec2f(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

fn twiddle(k: u32, m: u32) -> vec2f {
    let tw = twiddles[k * (N / (2u * m))];
    return vec2f(tw.x, -SIGN * tw.y);
}

// One radix-2 butterfly: columns (a + w b, a - w b).
fn butterfly(a: vec2f, b: vec2f, w: vec2f) -> mat2x2f {
    let t = cmul(b, w);
    return mat2x2f(a + t, a - t);
}

fn bit_reversed(i: u32) -> u32 {
    return reverseBits(i) >> (32u - LOG2N);
}

#if ALL_CHANNELS
var<workgroup> lane_r: array<vec2f, N>;
var<workgroup> lane_g: array<vec2f, N>;
var<workgroup> lane_b: array<vec2f, N>;

@compute @workgroup_size({{WG}})
fn cs_fft(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let base = wid.x * LINE_STRIDE;
    for (var i = lid; i < N; i += WG) {
        let j = bit_reversed(i);
        let c = data[base + i * STRIDE];
        lane_r[j] = c.r;
        lane_g[j] = c.g;
        lane_b[j] = c.b;
    }
    workgroupBarrier();
    for (var s = 0u; s < LOG2N; s++) {
        let m = 1u << s;
        for (var j = lid; j < N / 2u; j += WG) {
            let k = j & (m - 1u);
            let i0 = ((j >> s) << (s + 1u)) + k;
            let w = twiddle(k, m);
            let i1 = i0 + m;
            let r = butterfly(lane_r[i0], lane_r[i1], w);
            let g = butterfly(lane_g[i0], lane_g[i1], w);
            let b = butterfly(lane_b[i0], lane_b[i1], w);
            lane_r[i0] = r[0];
            lane_r[i1] = r[1];
            lane_g[i0] = g[0];
            lane_g[i1] = g[1];
            lane_b[i0] = b[0];
            lane_b[i1] = b[1];
        }
        workgroupBarrier();
    }
    for (var i = lid; i < N; i += WG) {
        data[base + i * STRIDE] = C3(lane_r[i], lane_g[i], lane_b[i]);
    }
}
#else
var<workgroup> lane: array<vec2f, N>;

fn load_c(i: u32, ch: u32) -> vec2f {
    if (ch == 0u) {
        return data[i].r;
    }
    if (ch == 1u) {
        return data[i].g;
    }
    return data[i].b;
}

fn store_c(i: u32, ch: u32, v: vec2f) {
    if (ch == 0u) {
        data[i].r = v;
    } else if (ch == 1u) {
        data[i].g = v;
    } else {
        data[i].b = v;
    }
}

@compute @workgroup_size({{WG}})
fn cs_fft(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_index) lid: u32,
) {
    let base = wid.x * LINE_STRIDE;
    for (var ch = 0u; ch < 3u; ch++) {
        for (var i = lid; i < N; i += WG) {
            lane[bit_reversed(i)] = load_c(base + i * STRIDE, ch);
        }
        workgroupBarrier();
        for (var s = 0u; s < LOG2N; s++) {
            let m = 1u << s;
            for (var j = lid; j < N / 2u; j += WG) {
                let k = j & (m - 1u);
                let i0 = ((j >> s) << (s + 1u)) + k;
                let i1 = i0 + m;
                let v = butterfly(lane[i0], lane[i1], twiddle(k, m));
                lane[i0] = v[0];
                lane[i1] = v[1];
            }
            workgroupBarrier();
        }
        for (var i = lid; i < N; i += WG) {
            store_c(base + i * STRIDE, ch, lane[i]);
        }
        workgroupBarrier();
    }
}
#endif
