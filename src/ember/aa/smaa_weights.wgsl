// SMAA's second pass: blending weights (Jimenez et al. 2012, section 3.2,
// orthogonal patterns). For an edge at the top of the pixel (a horizontal
// one, between its row and the row above) the search walks along the edge
// both ways, up to MAX_DISTANCE - 1 pixels, to where it ends or meets a
// crossing edge (SMAA's searches stop there too: a checkerboard's rows are
// one edge through many junctions, which are not one silhouette); at each
// end the crossing edges say which way the silhouette steps there: into the
// pixel's own row, into the neighbour's, or neither (none, or both: a
// junction).
// The area texture (ember.aa.smaa.area_texture, computed from the line those
// patterns reconstruct) gives, for the distances and the two patterns, the
// fraction of this pixel that takes the neighbour's colour and the fraction
// of the neighbour that takes this pixel's, for the frame's sampling offset
// across the edge (SMAA T2x's jittered frames; 0 for 1x). A left edge (a
// vertical one) is
// the same along the column.
//
// Corners (SMAA's corner detection): a crossing edge that goes on beyond the
// next row (column) is the side of a shape, not the one-pixel step of a
// slanted silhouette, and the pattern would round the shape's corner off;
// there the area of the end nearer the pixel keeps only CORNER_ROUNDING of
// itself (both ends' half each when the pixel is midway).
//
// Output: r = this pixel toward the one above, g = the one above toward this
// one, b = this pixel toward the one to its left, a = the left one toward
// this one.
//
// Template values: MAX_DISTANCE (the area texture's distances 0..D-1),
// CORNER_ROUNDING (f32, 0 keeps corners sharp, 1 rounds them fully).
#include <common/fullscreen.wgsl>

struct SmaaWeightsParams {
    // x: the area block (ember.aa.smaa.AREA_OFFSETS) of horizontal edges,
    // y: of vertical edges, zw: unused
    offsets: vec4u,
};

@group(0) @binding(0) var edges: texture_2d<f32>;
@group(0) @binding(1) var area: texture_2d<f32>;
@group(0) @binding(2) var<uniform> params: SmaaWeightsParams;

const D: i32 = {{MAX_DISTANCE}};
const CORNER_ROUNDING: f32 = {{CORNER_ROUNDING}};

// Edges at q (r: left side, g: top side); none outside the image.
fn edge_at(q: vec2i) -> vec2f {
    let size = vec2i(textureDimensions(edges));
    if (any(q < vec2i(0)) || any(q >= size)) {
        return vec2f(0.0);
    }
    return textureLoad(edges, q, 0).rg;
}

// An end's pattern from its crossing edges on the pixel's side and on the
// neighbour's: 1 own side, 2 the other's, 0 neither or both.
fn pattern(own: f32, other: f32) -> i32 {
    let o = own > 0.5;
    let n = other > 0.5;
    return select(0, select(2, 1, o), o != n);
}

fn lookup(block: u32, near: i32, far: i32, e_near: i32, e_far: i32) -> vec2f {
    let y = 3 * D * i32(block) + e_near * D + near;
    return textureLoad(area, vec2i(e_far * D + far, y), 0).rg;
}

// The weight left of a pattern's area by the corners at its ends: c_near,
// c_far say whether each end's crossing goes on (a corner).
fn corner_factor(near: i32, far: i32, c_near: bool, c_far: bool) -> f32 {
    let cut = 1.0 - CORNER_ROUNDING;
    var k = 1.0;
    if (near <= far && c_near) {
        k -= cut * select(1.0, 0.5, near == far);
    }
    if (far <= near && c_far) {
        k -= cut * select(1.0, 0.5, near == far);
    }
    return max(k, 0.0);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let e = edge_at(p);
    var out = vec4f(0.0);
    if (e.g > 0.5) {
        // a horizontal edge along the pixel's top: walk left and right
        var l = 0;
        for (; l < D - 1; l++) {
            let q = p + vec2i(-l, 0);  // its left side: a crossing ends it
            if (edge_at(q).r + edge_at(q + vec2i(0, -1)).r > 0.5) { break; }
            if (edge_at(q + vec2i(-1, 0)).g < 0.5) { break; }
        }
        var r = 0;
        for (; r < D - 1; r++) {
            let q = p + vec2i(r + 1, 0);  // the next pixel's left side
            if (edge_at(q).r + edge_at(q + vec2i(0, -1)).r > 0.5) { break; }
            if (edge_at(q).g < 0.5) { break; }
        }
        let x0 = p.x - l;
        let x1 = p.x + r + 1;
        var en = pattern(edge_at(vec2i(x0, p.y)).r, edge_at(vec2i(x0, p.y - 1)).r);
        var ef = pattern(edge_at(vec2i(x1, p.y)).r, edge_at(vec2i(x1, p.y - 1)).r);
        // an end beyond the search is unknown
        en = select(en, 0, l == D - 1);
        ef = select(ef, 0, r == D - 1);
        // a crossing that goes on past the next row is a corner
        let cn = (en == 1 && edge_at(vec2i(x0, p.y + 1)).r > 0.5)
            || (en == 2 && edge_at(vec2i(x0, p.y - 2)).r > 0.5);
        let cf = (ef == 1 && edge_at(vec2i(x1, p.y + 1)).r > 0.5)
            || (ef == 2 && edge_at(vec2i(x1, p.y - 2)).r > 0.5);
        out = vec4f(lookup(params.offsets.x, l, r, en, ef) * corner_factor(l, r, cn, cf), out.ba);
    }
    if (e.r > 0.5) {
        // a vertical edge along the pixel's left: walk up and down
        var u = 0;
        for (; u < D - 1; u++) {
            let q = p + vec2i(0, -u);  // its top side: a crossing ends it
            if (edge_at(q).g + edge_at(q + vec2i(-1, 0)).g > 0.5) { break; }
            if (edge_at(q + vec2i(0, -1)).r < 0.5) { break; }
        }
        var d = 0;
        for (; d < D - 1; d++) {
            let q = p + vec2i(0, d + 1);  // the next pixel's top side
            if (edge_at(q).g + edge_at(q + vec2i(-1, 0)).g > 0.5) { break; }
            if (edge_at(q).r < 0.5) { break; }
        }
        let y0 = p.y - u;
        let y1 = p.y + d + 1;
        var en = pattern(edge_at(vec2i(p.x, y0)).g, edge_at(vec2i(p.x - 1, y0)).g);
        var ef = pattern(edge_at(vec2i(p.x, y1)).g, edge_at(vec2i(p.x - 1, y1)).g);
        en = select(en, 0, u == D - 1);
        ef = select(ef, 0, d == D - 1);
        let cn = (en == 1 && edge_at(vec2i(p.x + 1, y0)).g > 0.5)
            || (en == 2 && edge_at(vec2i(p.x - 2, y0)).g > 0.5);
        let cf = (ef == 1 && edge_at(vec2i(p.x + 1, y1)).g > 0.5)
            || (ef == 2 && edge_at(vec2i(p.x - 2, y1)).g > 0.5);
        out = vec4f(out.rg, lookup(params.offsets.y, u, d, en, ef) * corner_factor(u, d, cn, cf));
    }
    return out;
}
