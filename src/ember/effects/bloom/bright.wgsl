// Bloom bright pass: threshold on Rec.709 luminance with the quadratic soft knee
// of Unity's PostProcessing v2 bloom prefilter (the curve Bevy's bloom also uses
// as its "soft threshold"). knee is the half-width of the quadratic blend, in
// luminance units; with knee 0 everything below the threshold is dropped.
#include <common/color.wgsl>

fn soft_threshold(c_in: vec3f, threshold: f32, knee: f32) -> vec3f {
    let c = max(c_in, vec3f(0.0));
    let br = luminance(c);
    var soft = clamp(br - threshold + knee, 0.0, 2.0 * knee);
    soft = soft * soft / (4.0 * knee + 1e-5);
    let w = max(soft, br - threshold) / max(br, 1e-5);
    return c * w;
}
