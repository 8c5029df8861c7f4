// Lateral chromatic aberration (ember.effects.chromatic_aberration): each
// wavelength is read at a radially scaled position about the image centre,
// c + (p - c) * (1 - strength * t), the first-order model of transverse
// colour (a magnification that depends on wavelength; see W. J. Smith,
// "Modern Optical Engineering", on lateral colour). Red has t = 1, green 0,
// blue `blue_shift`; with more than 3 samples the taps run along the spectrum
// and each channel averages them with a tent response (a partition of unity,
// so flat colour is kept).

// Bilinear from the four nearest pixels at pixel position q (centres at
// k + 0.5), clamped to the edge; done by hand so that any input format
// filters the same, exactly.
fn bilinear_rgb(q: vec2f) -> vec3f {
    let p = q - 0.5;
    let p0 = floor(p);
    let f = p - p0;
    let i = vec2i(p0);
    let top = mix(load_color(i).rgb, load_color(i + vec2i(1, 0)).rgb, f.x);
    let bottom = mix(load_color(i + vec2i(0, 1)).rgb,
                     load_color(i + vec2i(1, 1)).rgb, f.x);
    return mix(top, bottom, f.y);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let centre = 0.5 * pass_info.size.xy;
    let d = in.position.xy - centre;
    let n = max(params.samples, 3);
    var total = vec3f(0.0);
    var weight = vec3f(0.0);
    for (var k = 0; k < n; k++) {
        let tau = f32(k) / f32(n - 1);
        let t = select(params.blue_shift * (2.0 * tau - 1.0), 1.0 - 2.0 * tau,
                       tau < 0.5);
        let w = max(vec3f(1.0 - 2.0 * tau, 1.0 - abs(2.0 * tau - 1.0),
                          2.0 * tau - 1.0), vec3f(0.0));
        let q = centre + d * (1.0 - params.strength * t);
        total += w * bilinear_rgb(q);
        weight += w;
    }
    let a = load_color(vec2i(in.position.xy)).a;
    return vec4f(total / weight, a);
}
