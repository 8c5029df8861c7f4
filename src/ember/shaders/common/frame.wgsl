// Per-view uniforms and the scene's light list (bind group 0), shared by all paths.
#include <common/frame_types.wgsl>

@group(0) @binding(0) var<uniform> frame: FrameUniforms;
@group(0) @binding(1) var<storage, read> lights: array<Light>;
