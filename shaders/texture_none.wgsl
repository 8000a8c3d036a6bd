// The untextured variant: base colour is the material factor. Alpha masks in an untextured
// scene use the factor's alpha (a whole material is either cut out or not).

fn base_color(tri: GpuTriangle, b: vec3<f32>) -> vec4<f32> {
    return load_material(tri.material).base_color;
}

fn emission(tri: GpuTriangle, b: vec3<f32>) -> vec3<f32> {
    return load_material(tri.material).emissive;
}
