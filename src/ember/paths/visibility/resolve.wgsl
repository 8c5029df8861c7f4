// Visibility buffer, pass 3: shade every pixel from its triangle ID.
// Each material draws the tiles the classification found for it; a fragment
// fetches its instance and triangle, transforms the three vertices exactly as
// the mesh passes do, and rebuilds perspective-correct barycentrics and their
// screen-space derivatives analytically ("The Visibility Buffer", Burns & Hunt,
// JCGT 2013; "Deferred Attribute Interpolation for Memory-Efficient Deferred
// Shading", Schied & Dachsbacher, HPG 2015). The barycentrics come from the
// clip-space vertices as 2D homogeneous edge functions ("Triangle Scan
// Conversion using 2D Homogeneous Coordinates", Olano & Greer, 1997), which
// stay valid when a vertex lies behind the eye. The uv derivatives drive
// textureSampleGrad, so texture LOD matches a rasterized surface's.
// Shading is the surface shading every path shares, with the pixel's cluster
// list (group 3).
// Template values: GEOMETRY_GROUP, ALPHA_MASK (unused here: false), CLEARCOAT
// (bool: the material's coat is shaded; one pipeline per variant).
#include <common/mesh.wgsl>
#include <common/surface.wgsl>
#include <common/light_grid.wgsl>
#include "geometry.wgsl"

@group(2) @binding(5) var<storage, read> tile_lists: array<u32>;
@group(2) @binding(6) var ids: texture_2d<u32>;

struct TileOut {
    @builtin(position) position: vec4f,
    @location(0) @interpolate(flat) material: u32,
};

// Six vertices per tile: vertex_index / 6 is the entry of the tile lists,
// whose list (entry / tiles) is the material.
@vertex
fn vs_tile(@builtin(vertex_index) vi: u32) -> TileOut {
    let entry = vi / 6u;
    let corner = vi % 6u;
    let tile = tile_lists[entry];
    let t = vec2u(tile % vis.ids.z, tile / vis.ids.z);
    let c = vec2u(
        select(0u, 1u, corner == 1u || corner == 4u || corner == 5u),
        select(0u, 1u, corner == 2u || corner == 3u || corner == 5u),
    );
    let size = vec2f(vis.size.xy);
    let px = min(vec2f((t + c) * vis.size.z), size);
    var out: TileOut;
    // z = 0 is the far plane of reversed Z: the depth test keeps covered pixels.
    out.position = vec4f(px.x / size.x * 2.0 - 1.0, 1.0 - px.y / size.y * 2.0, 0.0, 1.0);
    out.material = entry / vis.ids.w;
    return out;
}

struct Rebuilt {
    v: VertexOut,
    front: bool,
    duv_dx: vec4f,  // both UV sets, as VertexOut.uv
    duv_dy: vec4f,
};

fn rebuild(frag_xy: vec2f, item: u32, info: vec4u, triangle: u32) -> Rebuilt {
    let inst = instances[item];
    let nm = mat3x3f(inst.normal0.xyz, inst.normal1.xyz, inst.normal2.xyz);
    let vi = triangle_vertices(info, triangle);
    var clip: array<vec4f, 3>;
    var world: array<vec3f, 3>;
    var nrm: array<vec3f, 3>;
    var tan: array<vec4f, 3>;
    var uv: array<vec4f, 3>;
    for (var k = 0u; k < 3u; k++) {
        let pv = pool_vertex(vi[k]);
        let w = inst.model * vec4f(pv.position, 1.0);
        clip[k] = frame.view_proj * w;
        world[k] = w.xyz;
        nrm[k] = pv.normal * nm;
        tan[k] = vec4f((inst.model * vec4f(pv.tangent.xyz, 0.0)).xyz,
                       pv.tangent.w * inst.normal0.w);
        uv[k] = pv.uv;
    }
    // Edge functions of the triangle in 2D homogeneous coordinates (x, y, w):
    // at NDC point p, b_i is proportional to dot(e_i, (p, 1)).
    let r0 = clip[0].xyw;
    let r1 = clip[1].xyw;
    let r2 = clip[2].xyw;
    let e0 = cross(r1, r2);
    let e1 = cross(r2, r0);
    let e2 = cross(r0, r1);
    let ndc = vec2f(frag_xy.x * frame.viewport.z * 2.0 - 1.0,
                    1.0 - frag_xy.y * frame.viewport.w * 2.0);
    let p = vec3f(ndc, 1.0);
    let u = vec3f(dot(e0, p), dot(e1, p), dot(e2, p));
    let s = u.x + u.y + u.z;
    let b = u / s;
    // d b / d ndc, then per pixel (NDC y grows upward, pixel rows downward).
    let ex = vec3f(e0.x, e1.x, e2.x);
    let ey = vec3f(e0.y, e1.y, e2.y);
    let db_dx = (ex - b * (ex.x + ex.y + ex.z)) / s * (2.0 * frame.viewport.z);
    let db_dy = (ey - b * (ey.x + ey.y + ey.z)) / s * (-2.0 * frame.viewport.w);

    var r: Rebuilt;
    r.v.clip = vec4f(frag_xy, 0.0, 1.0);
    r.v.world_pos = b.x * world[0] + b.y * world[1] + b.z * world[2];
    r.v.normal = b.x * nrm[0] + b.y * nrm[1] + b.z * nrm[2];
    r.v.tangent = b.x * tan[0] + b.y * tan[1] + b.z * tan[2];
    r.v.uv = b.x * uv[0] + b.y * uv[1] + b.z * uv[2];
    r.duv_dx = db_dx.x * uv[0] + db_dx.y * uv[1] + db_dx.z * uv[2];
    r.duv_dy = db_dy.x * uv[0] + db_dy.y * uv[1] + db_dy.z * uv[2];
    // The determinant's sign is the winding as seen from the eye, which is
    // what the rasterizer's front-facing test measures.
    r.front = dot(r0, e0) > 0.0;
    return r;
}

@fragment
fn fs_resolve(in: TileOut) -> @location(0) vec4f {
    let id = unpack_id(textureLoad(ids, vec2u(in.position.xy), 0).xy);
    if (id.x == NO_SLOT) {
        discard;
    }
    let item = visible[id.x];
    let info = item_info[item];
    if (info.z != in.material) {
        discard;
    }
    let r = rebuild(in.position.xy, item, info, id.y);
    let m = sample_material_grad(r.v.uv, r.duv_dx, r.duv_dy);
    let n = material_normal_grad(r.v, r.front, r.duv_dx, r.duv_dy);
    let v = normalize(frame.camera_pos.xyz - r.v.world_pos);
    var s = make_surface(r.v.world_pos, n, v, m.base_color, m.metallic, m.roughness,
                         m.occlusion, m.emissive, m.alpha, m.dielectric_f0,
                         m.dielectric_f90);
#if CLEARCOAT
    let coat = sample_coat_grad(r.v, r.front, r.duv_dx, r.duv_dy);
    s = with_coat(s, coat.factor, coat.roughness, coat.normal);
#endif
    let c = shade_surface(s, geometric_normal(r.v, r.front), in.position.xy, false);
    return vec4f(c, 1.0);
}
