// Automatic exposure from a luminance histogram computed on the GPU.
//   cs_clear      zero the histogram (a pooled buffer);
//   cs_histogram  one invocation per pixel: log2 luminance into BINS bins over
//                 [min_log, max_log] (workgroup-local atomics, then global);
//   cs_adapt      one workgroup: the mean log luminance of the pixels between
//                 the low and high percentiles, the EV100 that maps it to
//                 middle grey, and exponential adaptation from the previous
//                 frame's value (the state buffer lives across frames).
// The histogram method and the percentile window follow the auto exposure of
// Unreal Engine and Bevy; EV100 and the exposure scale 1 / (1.2 * 2^EV100)
// follow Lagarde & de Rousiers, "Moving Frostbite to Physically Based
// Rendering" (SIGGRAPH 2014), with the calibration constant K = 12.5.
//
// The HDR colour arrives pre-exposed: the lit passes wrote radiance times the
// frame's camera_pos.w (under automatic exposure, the previous frame's scale,
// copied there on the GPU). The histogram divides it back out, and the state
// keeps it (pre) for the display transform, which applies scale / pre.
#include <common/color.wgsl>
#include <common/frame_types.wgsl>

const BINS = {{BINS}}u;

struct ExposureParams {
    range: vec4f,    // min_log2, max_log2 (luminance), low and high percentile (0..1)
    adapt: vec4f,    // rate (1/s) toward a higher EV, rate toward a lower EV, frame seconds,
                     // compensation (EV)
    limits: vec4f,   // min EV100, max EV100, 1 = first frame (no adaptation), unused
};

struct ExposureState {
    ev100: f32,         // the adapted EV100
    scale: f32,         // its exposure scale 1 / (1.2 * 2^ev100)
    target_ev100: f32,  // this frame's metered EV100
    frames: f32,        // frames seen
    pre: f32,           // the pre-exposure this frame's HDR colour was written with
};

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: ExposureParams;
@group(0) @binding(2) var<storage, read_write> histogram: array<atomic<u32>, BINS>;
@group(0) @binding(3) var<storage, read_write> state: ExposureState;
@group(0) @binding(4) var<uniform> frame: FrameUniforms;

var<workgroup> local_bins: array<atomic<u32>, BINS>;

fn bin_of(l: f32) -> u32 {
    // Black and non-finite pixels fall in bin 0, which the percentile window
    // skips over like any other bin: they carry no exposure information.
    let bits = bitcast<u32>(l) & 0x7f800000u;
    if (l <= 0.0 || bits == 0x7f800000u) {
        return 0u;
    }
    let t = (log2(l) - params.range.x) / (params.range.y - params.range.x);
    return u32(clamp(t * f32(BINS - 2u), 0.0, f32(BINS - 2u))) + 1u;
}

// Pooled buffers keep old contents: zero the histogram first.
@compute @workgroup_size(64)
fn cs_clear(@builtin(global_invocation_id) gid: vec3u) {
    if (gid.x < BINS) {
        atomicStore(&histogram[gid.x], 0u);
    }
}

@compute @workgroup_size(16, 16)
fn cs_histogram(@builtin(global_invocation_id) gid: vec3u,
                @builtin(local_invocation_index) lid: u32) {
    for (var i = lid; i < BINS; i += 256u) {
        atomicStore(&local_bins[i], 0u);
    }
    workgroupBarrier();
    let size = textureDimensions(hdr, 0);
    if (gid.x < size.x && gid.y < size.y) {
        let c = textureLoad(hdr, vec2i(gid.xy), 0).rgb;
        atomicAdd(&local_bins[bin_of(luminance(c) / frame.camera_pos.w)], 1u);
    }
    workgroupBarrier();
    for (var i = lid; i < BINS; i += 256u) {
        let n = atomicLoad(&local_bins[i]);
        if (n > 0u) {
            atomicAdd(&histogram[i], n);
        }
    }
}

// Log2 luminance at the centre of bin b (b >= 1).
fn bin_log2(b: u32) -> f32 {
    let t = (f32(b - 1u) + 0.5) / f32(BINS - 2u);
    return params.range.x + t * (params.range.y - params.range.x);
}

@compute @workgroup_size(1)
fn cs_adapt() {
    var total = 0u;
    for (var b = 0u; b < BINS; b++) {
        total += atomicLoad(&histogram[b]);
    }
    // Percentile window over every pixel; the pixels in it are averaged in log2.
    let lo = params.range.z * f32(total);
    let hi = params.range.w * f32(total);
    var below = 0.0;
    var weight = 0.0;
    var sum = 0.0;
    for (var b = 0u; b < BINS; b++) {
        let n = f32(atomicLoad(&histogram[b]));
        let start = below;
        let end = below + n;
        below = end;
        let w = max(0.0, min(end, hi) - max(start, lo));
        if (w > 0.0 && b > 0u) {
            sum += w * bin_log2(b);
            weight += w;
        }
    }
    var target_ev = state.target_ev100;
    if (weight > 0.0) {
        // EV100 of an average luminance L: log2(L * 100 / K).
        let avg_log2 = sum / weight;
        target_ev = avg_log2 + log2(100.0 / 12.5) - params.adapt.w;
    }
    target_ev = clamp(target_ev, params.limits.x, params.limits.y);
    var ev = target_ev;
    if (params.limits.z < 0.5) {
        let prev = state.ev100;
        let speed = select(params.adapt.y, params.adapt.x, target_ev > prev);
        ev = prev + (target_ev - prev) * (1.0 - exp(-params.adapt.z * speed));
    }
    state.ev100 = ev;
    state.scale = 1.0 / (1.2 * exp2(ev));
    state.target_ev100 = target_ev;
    state.frames = state.frames + 1.0;
    state.pre = frame.camera_pos.w;
}
