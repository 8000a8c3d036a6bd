// a*b - c*d with exact products: f32 products are exact in f64, so the sign is exact
// (Woop et al. 2013, section 3), as on the CPU.
fn exact_edge(a: f32, b: f32, c: f32, d: f32) -> f32 {
    return f32(f64(a) * f64(b) - f64(c) * f64(d));
}
