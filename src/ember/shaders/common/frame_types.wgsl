// The per-view uniform block and the light record, shared by every pass.
// Python declares the same structs once (ember.frame.uniforms.FRAME_UNIFORMS
// and LIGHT) and packs them by name; a test checks the two against each other.

struct FrameUniforms {
    view: mat4x4f,
    proj: mat4x4f,
    view_proj: mat4x4f,
    inv_view_proj: mat4x4f,
    shadow_view_proj: mat4x4f,
    prev_view_proj: mat4x4f,  // the previous frame's view_proj, without its jitter
    camera_pos: vec4f,     // xyz world position, w: pre-exposure (what lit passes multiply radiance by)
    sun_dir: vec4f,        // xyz unit vector toward the sun, w: 1 when there is a sun
    sun_color: vec4f,      // rgb: colour * illuminance, w: 1 when the sun casts shadows
    sky_color: vec4f,      // rgb zenith radiance
    ground_color: vec4f,   // rgb nadir radiance
    shadow_params: vec4f,  // x: 1/resolution, y: depth bias, z: normal bias (m), w: PCF radius (texels)
    viewport: vec4f,       // width, height, 1/width, 1/height
    jitter: vec4f,         // xy: this frame's projection offset in NDC, zw: the previous frame's
    counts: vec4u,         // x: light count, y: lights [0, y) are unbounded, z: frame index
    time: vec4f,           // x: seconds since the first frame, y: seconds since the previous,
                           // z: material textures' footprint scale, 2^(LOD bias) (0: 1)
    shadow_cascades: array<mat4x4f, 4>,  // world to each cascade's map (the first: shadow_view_proj with one)
    shadow_splits: vec4f,      // far view depth of each cascade (m)
    shadow_depth_bias: vec4f,  // each cascade's depth bias, in its map's depth units
    shadow_normal_bias: vec4f, // each cascade's normal offset (m)
    shadow_cascade: vec4f,     // x: cascade count, y: blend fraction, z: 1 to tint by cascade, w: PCF taps each side of the centre
    shadow_texel: vec4f,       // each cascade's texel side (m)
    shadow_depth_range: vec4f, // each cascade's metres per unit of map depth
    shadow_pcss: vec4f,        // x: 1 for contact-hardening shadows, y: penumbra width (m) a metre behind a blocker
    env_params: vec4f,     // x: environment intensity, y/z: cos/sin of its rotation about +Y, w: its radiance's last mip
    env_background: vec4f, // rgb: background colour, w: the radiance mip shown as the background (< 0: the colour)
    env_sun_dir: vec4f,    // xyz: toward the sky's sun, w: cos of its disc's angular radius
    env_sun: vec4f,        // rgb: the sky's sun disc radiance (0 for a map or a blurred background)
    fog_params: vec4f,     // x: fog kind (0 none, 1 depth, 2 height), y: depth mode (0 linear, 1 exp, 2 exp2),
                           // z: start distance (m), w: cutoff distance (m, <= 0: none)
    fog_color: vec4f,      // rgb: the fog's radiance, w: 1 to take the sky's in the view direction
    fog_layer0: vec4f,     // height fog's density (1/m), falloff (1/m), height (m); depth fog's density, end;
                           // w: unused
    fog_layer1: vec4f,     // the second height-fog layer's density, falloff, height (density 0: none)
    fog_extra: vec4f,      // x: most opacity, y: the sky's fog distance (m), z: the sun lobe's scattering,
                           // w: its exponent
    fog_grid: vec4f,       // volumetric fog's froxels: x near (m: the first slice's far end), y far (m),
                           // z depth slices, w slices per natural-log unit past near (0 without)
};

// A punctual light. 64 bytes.
struct Light {
    position_range: vec4f,   // xyz position, w: range (0 = unbounded)
    color_kind: vec4f,       // rgb colour * intensity, w: kind (0 directional, 1 point, 2 spot)
    direction_scale: vec4f,  // xyz unit direction the light points to, w: spot angle scale
    spot_offset: vec4f,      // x: spot angle offset, y: first record of the light's
                             // shadow in local_shadows (-1: none), z: 1 for a cube
};
