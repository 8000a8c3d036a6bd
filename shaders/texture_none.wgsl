// The untextured variant: base colour is the material factor. Alpha masks in an untextured
// scene use the factor's alpha (a whole material is either cut out or not).

fn base_color(tri: GpuTriangle, c: vec3<u32>, b: vec3<f32>, lod: f32) -> vec4<f32> {
    return load_material(tri.material).base_color;
}

fn emission(tri: GpuTriangle, c: vec3<u32>, b: vec3<f32>, lod: f32) -> vec3<f32> {
    return load_material(tri.material).emissive;
}

fn alpha_level0(tri: GpuTriangle, b: vec3<f32>) -> f32 {
    return load_material(tri.material).base_color.w;
}

fn surface_lod(tri: GpuTriangle, t: f32, dir: vec3<f32>) -> f32 {
    return NO_LOD;
}
