// Direction conventions shared by the environment passes (and by the numpy
// twins in ember.environment.equirect).
//
// Equirect: for texel centre (u, v) in [0, 1]^2, phi = (u - 0.5) * 2 pi and
// theta = v * pi (polar angle from +Y); d = (sin theta sin phi, cos theta,
// -sin theta cos phi). v = 0 is the zenith, u = 0.5 looks toward -Z and
// u = 0.75 toward +X.
//
// Cube: WebGPU / Vulkan layer order +X, -X, +Y, -Y, +Z, -Z with the face
// coordinates of the cube-map selection table (Vulkan specification,
// "Cube Map Face Selection"; the same table as OpenGL's), so that sampling a
// cube view along a world direction returns what was written for it here.

const ENV_PI = 3.14159265358979;

fn equirect_direction(uv: vec2f) -> vec3f {
    let phi = (uv.x - 0.5) * 2.0 * ENV_PI;
    let theta = uv.y * ENV_PI;
    let st = sin(theta);
    return vec3f(st * sin(phi), cos(theta), -st * cos(phi));
}

fn direction_to_equirect(d: vec3f) -> vec2f {
    let n = normalize(d);
    let phi = atan2(n.x, -n.z);
    let theta = acos(clamp(n.y, -1.0, 1.0));
    return vec2f(phi / (2.0 * ENV_PI) + 0.5, theta / ENV_PI);
}

// Unnormalised direction through face coordinates st in [-1, 1]^2 (s to the
// right, t down the face's rows) of cube face `face`.
fn cube_direction(face: u32, st: vec2f) -> vec3f {
    let s = st.x;
    let t = st.y;
    switch face {
        case 0u: { return vec3f(1.0, -t, -s); }
        case 1u: { return vec3f(-1.0, -t, s); }
        case 2u: { return vec3f(s, 1.0, t); }
        case 3u: { return vec3f(s, -1.0, -t); }
        case 4u: { return vec3f(s, -t, 1.0); }
        default: { return vec3f(-s, -t, -1.0); }
    }
}

// Face coordinates of texel `xy` of a face `size` texels wide, at offset `o`
// inside the texel (0.5 = its centre).
fn texel_st(xy: vec2u, o: vec2f, size: u32) -> vec2f {
    return (vec2f(xy) + o) / f32(size) * 2.0 - 1.0;
}

// Solid angle of the part of a cube face between the face centre and (x, y):
// the area element of the unit cube's face projected onto the sphere,
// integrated in closed form ("Cubemap Texel Solid Angle", Driscoll 2012).
fn face_area(x: f32, y: f32) -> f32 {
    return atan2(x * y, sqrt(x * x + y * y + 1.0));
}

fn texel_solid_angle(xy: vec2u, size: u32) -> f32 {
    let inv = 1.0 / f32(size);
    let x0 = f32(xy.x) * 2.0 * inv - 1.0;
    let y0 = f32(xy.y) * 2.0 * inv - 1.0;
    let x1 = x0 + 2.0 * inv;
    let y1 = y0 + 2.0 * inv;
    return face_area(x0, y0) - face_area(x0, y1) - face_area(x1, y0) + face_area(x1, y1);
}
