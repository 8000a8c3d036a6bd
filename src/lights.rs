//! The one light model: [`pack_light`] turns a scene light into its [`GpuLight`] record and
//! [`LightModel`] evaluates that record, generic over the precision, so the scalar CPU path
//! (`shading.rs`), the packet path (`cpu/packet_shade.rs`, lane by lane) and the f64 reference
//! (`reference.rs`) all run this code; its WGSL twin is `light_term` in `shaders/shade.wgsl`.
//!
//! L_j = Φ_j / (4π d²) · cone · max(0, ω_i·n) · k/π for point and spot lights,
//! L_j = E_j · max(0, ω_i·n) · k/π for directional ones.
//!
//! A new light kind: its variant in `scene::LightKind`, its code in `layout.rs` and
//! `shaders/common.wgsl`, its packing and term here, and its term in `shaders/shade.wgsl` (and
//! the loaders that read it).

use std::ops::{Add, Div, Mul, Neg, Sub};

use glam::Vec3;

use crate::layout::{self, GpuLight, LIGHT_DIRECTIONAL, LIGHT_HARD_SPOT, LIGHT_SMOOTH_SPOT};
use crate::scene::{Light, LightKind};

/// The arithmetic the light model (and [`crate::octahedral::decode_as`]) needs: f32 for the
/// engines, f64 for the reference.
pub trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    const FOUR_PI: Self;
    const FRAC_1_PI: Self;
    fn of(x: f32) -> Self;
    fn sqrt(self) -> Self;
    /// IEEE maximum: a NaN operand gives the other.
    fn max(self, other: Self) -> Self;
    fn clamp(self, lo: Self, hi: Self) -> Self;
    fn is_finite(self) -> bool;
}

macro_rules! real {
    ($t:ident) => {
        impl Real for $t {
            const ZERO: $t = 0.0;
            const ONE: $t = 1.0;
            const FOUR_PI: $t = 4.0 * std::$t::consts::PI;
            const FRAC_1_PI: $t = std::$t::consts::FRAC_1_PI;
            #[inline(always)]
            fn of(x: f32) -> $t {
                x as $t
            }
            #[inline(always)]
            fn sqrt(self) -> $t {
                $t::sqrt(self)
            }
            #[inline(always)]
            fn max(self, other: $t) -> $t {
                $t::max(self, other)
            }
            #[inline(always)]
            fn clamp(self, lo: $t, hi: $t) -> $t {
                $t::clamp(self, lo, hi)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
        }
    };
}
real!(f32);
real!(f64);

#[inline(always)]
fn dot<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The record of a scene light that the engines read (the GPU as it is).
pub fn pack_light(l: &Light) -> GpuLight {
    let (kind, direction, cos_outer, cos_inner) = match l.kind {
        LightKind::Point => (layout::LIGHT_POINT, Vec3::Z, -1.0, -1.0),
        LightKind::HardSpot {
            direction,
            half_angle,
        } => {
            let c = half_angle.cos();
            (layout::LIGHT_HARD_SPOT, direction, c, c)
        }
        LightKind::SmoothSpot {
            direction,
            inner,
            outer,
        } => (
            layout::LIGHT_SMOOTH_SPOT,
            direction,
            outer.cos(),
            inner.cos(),
        ),
        LightKind::Directional { direction } => {
            (LIGHT_DIRECTIONAL, direction.normalize_or_zero(), -1.0, -1.0)
        }
    };
    GpuLight {
        position: l.position.into(),
        kind,
        power: l.power.into(),
        cos_outer,
        direction: direction.into(),
        cos_inner,
    }
}

/// A [`GpuLight`] with its constants decoded once, in precision `R`.
#[derive(Clone, Copy, Debug)]
pub struct LightModel<R> {
    kind: u32,
    position: [R; 3],
    direction: [R; 3],
    power: [R; 3],
    cos_outer: R,
    /// The glTF smooth cone's falloff, a(cos) = clamp(cos · scale + offset, 0, 1).
    smooth_scale: R,
    smooth_offset: R,
}

impl<R: Real> LightModel<R> {
    pub fn new(l: &GpuLight) -> Self {
        let v = |a: [f32; 3]| a.map(R::of);
        let (co, ci) = (R::of(l.cos_outer), R::of(l.cos_inner));
        let smooth_scale = R::ONE / (ci - co).max(R::of(0.001));
        LightModel {
            kind: l.kind,
            position: v(l.position),
            direction: v(l.direction),
            power: v(l.power),
            cos_outer: co,
            smooth_scale,
            smooth_offset: -co * smooth_scale,
        }
    }

    /// The cone factor toward unit direction `to_point` (from the light).
    #[inline(always)]
    pub fn cone(&self, to_point: [R; 3]) -> R {
        let cd = dot(to_point, self.direction);
        match self.kind {
            LIGHT_HARD_SPOT => {
                if cd >= self.cos_outer {
                    R::ONE
                } else {
                    R::ZERO
                }
            }
            LIGHT_SMOOTH_SPOT => {
                // glTF KHR_lights_punctual falloff.
                let a = (cd * self.smooth_scale + self.smooth_offset).clamp(R::ZERO, R::ONE);
                a * a
            }
            _ => R::ONE,
        }
    }

    /// The radiance this light sends back from a point at `position` with unit `normal`
    /// (facing the viewer) and reflectance `albedo`: Φ / (4π d²) · cone · max(0, ω_i·n) · k/π,
    /// or E · max(0, ω_i·n) · k/π for a directional light.
    /// Zero where it does not reach (behind the surface, or a light at the point or at
    /// infinity, which would give NaN). Branch-free but for the light kind, so lanes vectorise.
    #[inline(always)]
    pub fn term(&self, position: [R; 3], normal: [R; 3], albedo: [R; 3]) -> [R; 3] {
        if self.kind == LIGHT_DIRECTIONAL {
            // E · max(0, ω_i·n) · k/π, ω_i = −direction: no distance, no cone.
            let d = self.direction;
            let cos = dot([-d[0], -d[1], -d[2]], normal).max(R::ZERO);
            let term = |c: usize| (self.power[c] * cos) * (albedo[c] * R::FRAC_1_PI);
            return [0, 1, 2].map(|c| if cos > R::ZERO { term(c) } else { R::ZERO });
        }
        let p = self.position;
        let l = [p[0] - position[0], p[1] - position[1], p[2] - position[2]];
        let d2 = dot(l, l);
        let valid = d2 > R::ZERO && d2.is_finite();
        let d = d2.sqrt();
        let wi = [l[0] / d, l[1] / d, l[2] / d];
        let cos = dot(wi, normal).max(R::ZERO);
        let lit = valid && cos > R::ZERO;
        let scale = cos * self.cone([-wi[0], -wi[1], -wi[2]]) / (R::FOUR_PI * d2);
        let term = |c: usize| (self.power[c] * scale) * (albedo[c] * R::FRAC_1_PI);
        [0, 1, 2].map(|c| if lit { term(c) } else { R::ZERO })
    }
}
