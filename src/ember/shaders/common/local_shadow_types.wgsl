// One tile of the local lights' shadow atlas (a spot light's, or one face of a
// point light's cube). Python twin: ember.paths.local_shadows.LOCAL_SHADOW.
struct LocalShadow {
    view_proj: mat4x4f,
    rect: vec4f,    // the tile in atlas uv: xy its corner, zw its size
    params: vec4f,  // x: texel size (m) per metre from the light along its axis,
                    // y: depth bias numerator (NDC * m; divided by the view
                    // depth), z: normal offset (texels), w: PCF radius (texels)
};
