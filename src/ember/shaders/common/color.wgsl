// Colour helpers shared by every pass.

const LUMA_REC709 = vec3f(0.2126, 0.7152, 0.0722);

fn luminance(c: vec3f) -> f32 {
    return dot(c, LUMA_REC709);
}

// IEC 61966-2-1 sRGB transfer function (piecewise, not a 2.2 gamma).
fn srgb_encode(c: vec3f) -> vec3f {
    let lo = c * 12.92;
    let hi = 1.055 * pow(max(c, vec3f(0.0)), vec3f(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3f(0.0031308));
}

fn srgb_decode(c: vec3f) -> vec3f {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3f(2.4));
    return select(hi, lo, c <= vec3f(0.04045));
}
