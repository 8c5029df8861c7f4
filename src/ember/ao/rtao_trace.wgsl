// Any-hit ray queries against the BVH of ember.ao.bvh: a stack-based
// traversal of the depth-first node array (the left child follows its parent,
// the right one is named by it), slab tests against the boxes (Kay and Kajiya,
// "Ray tracing complex scenes", SIGGRAPH 1986, with the far distance widened
// by a few ulps as in Ize, "Robust BVH ray traversal", JCGT 2013, so that rays
// along a flat box's plane are not lost), and the triangles by Moller and
// Trumbore, "Fast, minimum storage ray/triangle intersection" (JGT 1997),
// both sides of each.
//
// The includer sets BVH_NODES and BVH_TRIANGLES (bindings of group 0) and
// STACK, at least the tree's depth plus one.

struct BvhNode {
    lo: vec3f,
    // interior: the right child's index; leaf: the first triangle's
    link: u32,
    hi: vec3f,
    // triangles in the leaf; 0 for an interior node
    count: u32,
};

struct BvhTriangle {
    v0: vec4f,
    v1: vec4f,
    v2: vec4f,
};

@group(0) @binding({{BVH_NODES}}) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding({{BVH_TRIANGLES}}) var<storage, read> bvh_triangles: array<BvhTriangle>;

const BVH_STACK: u32 = {{STACK}}u;

// Whether the ray o + t d, 0 <= t <= tmax, meets the box (inv_d = 1 / d).
fn bvh_box_hit(o: vec3f, inv_d: vec3f, lo: vec3f, hi: vec3f, tmax: f32) -> bool {
    let t0 = (lo - o) * inv_d;
    let t1 = (hi - o) * inv_d;
    let near = min(t0, t1);
    let far = max(t0, t1);
    let tn = max(max(near.x, near.y), max(near.z, 0.0));
    let tf = min(min(far.x, far.y), min(far.z, tmax)) * 1.0000004;
    return tn <= tf;
}

// Whether the ray meets triangle i at tmin < t < tmax.
fn bvh_triangle_hit(o: vec3f, d: vec3f, i: u32, tmin: f32, tmax: f32) -> bool {
    let tri = bvh_triangles[i];
    let e1 = tri.v1.xyz - tri.v0.xyz;
    let e2 = tri.v2.xyz - tri.v0.xyz;
    let p = cross(d, e2);
    let det = dot(e1, p);
    if (abs(det) < 1e-30) {
        return false;  // parallel to the plane
    }
    let inv = 1.0 / det;
    let s = o - tri.v0.xyz;
    let u = dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) {
        return false;
    }
    let q = cross(s, e1);
    let v = dot(d, q) * inv;
    if (v < 0.0 || u + v > 1.0) {
        return false;
    }
    let t = dot(e2, q) * inv;
    return t > tmin && t < tmax;
}

// Whether any triangle lies on the ray o + t d (d unit), 0 < t < tmax: the
// first hit found ends the walk. Children's boxes are tested before they are
// pushed, so the stack holds only nodes the ray enters.
fn bvh_occluded(o: vec3f, d: vec3f, tmin: f32, tmax: f32) -> bool {
    // A zero direction component's reciprocal is huge rather than infinite,
    // so that 0 * (1 / d) stays finite in the slab test.
    let safe = select(d, vec3f(1e-30), abs(d) < vec3f(1e-30));
    let inv_d = 1.0 / safe;
    let root = bvh_nodes[0];
    if (!bvh_box_hit(o, inv_d, root.lo, root.hi, tmax)) {
        return false;
    }
    var stack: array<u32, BVH_STACK>;
    stack[0] = 0u;
    var sp = 1u;
    loop {
        if (sp == 0u) {
            break;
        }
        sp -= 1u;
        let index = stack[sp];
        let node = bvh_nodes[index];
        if (node.count > 0u) {
            for (var i = node.link; i < node.link + node.count; i++) {
                if (bvh_triangle_hit(o, d, i, tmin, tmax)) {
                    return true;
                }
            }
            continue;
        }
        let left = bvh_nodes[index + 1u];
        let right = bvh_nodes[node.link];
        let hit_left = bvh_box_hit(o, inv_d, left.lo, left.hi, tmax);
        let hit_right = bvh_box_hit(o, inv_d, right.lo, right.hi, tmax);
        if (hit_right && sp < BVH_STACK) {
            stack[sp] = node.link;
            sp += 1u;
        }
        if (hit_left && sp < BVH_STACK) {
            stack[sp] = index + 1u;
            sp += 1u;
        }
    }
    return false;
}
