// Vignette (ember.effects.vignette): keep 1 - strength * smoothstep(radius,
// radius + softness, d) of the image, d the distance from the centre in
// half-diagonals (round on any aspect ratio); the rest goes to `color`.
@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = load_color(vec2i(in.position.xy));
    let aspect = pass_info.size.x * pass_info.size.w;
    let p = (in.position.xy * pass_info.size.zw - 0.5) * vec2f(aspect, 1.0);
    let d = length(p) / length(vec2f(0.5 * aspect, 0.5));
    let keep = 1.0 - params.strength * smoothstep(params.radius,
                                                  params.radius + params.softness, d);
    return vec4f(mix(params.color, c.rgb, keep), c.a);
}
