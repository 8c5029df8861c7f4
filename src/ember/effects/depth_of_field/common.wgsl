// Depth of field (ember.effects.depth_of_field): what every pass shares.
//
// A half-resolution scatter-as-gather bokeh after
//   J. Jimenez, "Next Generation Post Processing in Call of Duty: Advanced
//   Warfare", SIGGRAPH 2014 Advances in Real-Time Rendering: a signed circle
//   of confusion, separate near and far fields gathered at half resolution,
//   each sample weighted by whether its own CoC reaches the pixel and by its
//   energy 1 / (pi r^2), the near field carried with a coverage alpha and
//   composited over the far field at full resolution;
// and
//   G. Abadie, "A Life of a Bokeh", SIGGRAPH 2018 Advances in Real-Time
//   Rendering: the CoC from the physical camera (thin lens, f-number, sensor
//   size), the dilation of the near CoC so that out-of-focus foreground
//   spreads over sharp pixels behind it, and the fade between the sharp image
//   and the gathered fields over the first pixels of blur.
//
// CoC values are signed diameters in full-resolution pixels (near < 0 < far);
// the gather works in half-resolution texels, where a CoC of c pixels is a
// disk of radius |c| / 4.

struct DofParams {
    lens: vec4f,    // x: f-number, y: focus distance (m), z: sensor height (m), w: largest |CoC| (px)
    image: vec4f,   // xy: full-resolution size (px), zw: half-resolution size (texels)
    gather: vec4f,  // x: spiral samples, y: largest gather radius (half-resolution texels)
};

// How much of a pixel's blur shows: 0 up to a CoC of 1 px, 1 from 3 px on.
// Pixels whose CoC is under a pixel keep the sharp image exactly.
fn blur_amount(coc: f32) -> f32 {
    return saturate((abs(coc) - 1.0) * 0.5);
}

// A CoC (signed full-resolution diameter) as a half-resolution radius.
fn half_radius(coc: f32) -> f32 {
    return abs(coc) * 0.25;
}
