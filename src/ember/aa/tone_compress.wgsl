// The tone compression the supersampling and multisampling resolves filter
// in: each channel up to 1 is kept, above it v becomes 2 - 1/v (continuous
// with its slope at 1, below 2); tone_expand() inverts it. The _if forms
// leave the values linear unless `on`.

fn tone_compress(c: vec3f) -> vec3f {
    return select(c, 2.0 - 1.0 / max(c, vec3f(1e-6)), c > vec3f(1.0));
}

fn tone_expand(c: vec3f) -> vec3f {
    return select(c, 1.0 / (2.0 - min(c, vec3f(1.999))), c > vec3f(1.0));
}

fn tone_compress_if(c: vec3f, on: bool) -> vec3f {
    return select(c, tone_compress(c), on);
}

fn tone_expand_if(c: vec3f, on: bool) -> vec3f {
    return select(c, tone_expand(c), on);
}
