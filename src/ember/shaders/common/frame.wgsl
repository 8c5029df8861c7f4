// Per-view uniforms and the scene's light list (bind group 0), shared by all paths.
// The Python side that fills FrameUniforms is ember.paths.common.frame_uniforms;
// keep the two in step.

struct FrameUniforms {
    view: mat4x4f,
    proj: mat4x4f,
    view_proj: mat4x4f,
    inv_view_proj: mat4x4f,
    shadow_view_proj: mat4x4f,
    camera_pos: vec4f,     // xyz world position, w: exposure multiplier
    sun_dir: vec4f,        // xyz unit vector toward the sun, w: 1 when there is a sun
    sun_color: vec4f,      // rgb: colour * illuminance, w: 1 when the sun casts shadows
    sky_color: vec4f,      // rgb zenith radiance
    ground_color: vec4f,   // rgb nadir radiance
    shadow_params: vec4f,  // x: 1/resolution, y: depth bias, z: normal bias (m), w: PCF radius (texels)
    viewport: vec4f,       // width, height, 1/width, 1/height
    counts: vec4u,         // x: light count, y: lights [0, y) are unbounded (every pixel)
};

// A punctual light. 64 bytes; filled by ember.paths.common.pack_lights.
struct Light {
    position_range: vec4f,   // xyz position, w: range (0 = unbounded)
    color_kind: vec4f,       // rgb colour * intensity, w: kind (0 directional, 1 point, 2 spot)
    direction_scale: vec4f,  // xyz unit direction the light points to, w: spot angle scale
    spot_offset: vec4f,      // x: spot angle offset
};

@group(0) @binding(0) var<uniform> frame: FrameUniforms;
@group(0) @binding(1) var<storage, read> lights: array<Light>;
