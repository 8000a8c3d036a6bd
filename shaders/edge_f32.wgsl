// a*b - c*d for devices without shaderFloat64: Kahan's difference of products with fma,
// accurate to 1.5 ulp (Jeannerod, Louvet, Muller 2013); its sign matches the exact one except
// when the exact result is within that error of zero.
fn exact_edge(a: f32, b: f32, c: f32, d: f32) -> f32 {
    let cd = c * d;
    let err = fma(-c, d, cd);
    let dop = fma(a, b, -cd);
    return dop + err;
}
