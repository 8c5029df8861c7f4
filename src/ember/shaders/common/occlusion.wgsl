// Ambient occlusion applied to ambient light. Template values: AO_MULTI_BOUNCE,
// AO_BENT.
#include <common/brdf.wgsl>

// Whether the screen-space AO buffer holds GTAO's bent normal in gba (its
// specular occlusion is then taken from the bent normal). A flag, not a
// substituted value, so that the files including this one compile alone.
#if AO_BENT
const AO_HAS_BENT: bool = true;
#else
const AO_HAS_BENT: bool = false;
#endif

// The occlusion of a surface's diffuse ambient light. Under GTAO with its
// multi-bounce fit (AO_MULTI_BOUNCE, a pipeline variant), light that bounces
// between the occluders gives some back, more for brighter albedo: V' =
// max(V, ((a V + b) V + c) V) with a, b, c linear in the albedo ("Practical
// Realtime Strategies for Accurate Indirect Occlusion", Jimenez, Wu, Pesce
// and Jarabo 2016, eq. 10). Specular ambient takes the plain occlusion.
fn diffuse_occlusion(s: Surface) -> vec3f {
#if AO_MULTI_BOUNCE
    let v = s.occlusion;
    let albedo = s.diffuse_color;
    let a = 2.0404 * albedo - 0.3324;
    let b = -4.7951 * albedo + 0.6417;
    let c = 2.7552 * albedo + 0.6903;
    return max(vec3f(v), ((a * v + b) * v + c) * v);
#else
    return vec3f(s.occlusion);
#endif
}
