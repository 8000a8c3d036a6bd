//! The CPU engine: the reference ray caster, single- or multi-threaded, array or BVH.
//!
//! Work is split into bands of [`BAND`] rows spread over a rayon pool of exactly `threads`
//! threads (kept between renders); each band is traced straight into the image. Each pixel
//! depends only on its own ray, so the image is bit-identical for any thread count.

pub mod packet;
mod packet_shade;
pub(crate) mod simd;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::bvh::BvhPreset;
use crate::accel::Hit;
use crate::camera::{Camera, CameraFrame, Ray};
use crate::error::{Error, Result};
use crate::image::RadianceImage;
use crate::packed::PackedScene;
use crate::scene::{Light, LightKind, Scene};
use crate::settings::{Accel, RenderSettings};
use crate::shading::{self, SurfacePoint};
use crate::texture::RayCone;

/// Rows per band: one packet high, so a band is a row of 8×8 packets. 720 rows give 90 bands,
/// fine enough that work stealing leaves no thread idle for long, coarse enough that nothing is
/// allocated or copied per band.
pub const BAND: u32 = packet::PH;

/// Everything the debug trace of one pixel reports.
#[derive(Clone, Debug)]
pub struct PixelTrace {
    pub pixel: (u32, u32),
    pub ray: Ray,
    pub hit: Option<Hit>,
    pub surface: Option<SurfacePoint>,
    /// One term per light, in scene order.
    pub light_terms: Vec<Vec3>,
    pub radiance: Vec3,
}

impl PixelTrace {
    /// The trace as text, one step a line (what `eyerays render --pixel` prints and the viewer
    /// shows); `lights` are the lights the render used, in scene order.
    pub fn describe(&self, lights: &[Light]) -> String {
        let mut o = String::new();
        // Writing to a String cannot fail.
        let _ = self.write_to(&mut o, lights);
        o
    }

    fn write_to(&self, o: &mut String, lights: &[Light]) -> std::fmt::Result {
        use std::fmt::Write;
        writeln!(o, "pixel ({}, {})", self.pixel.0, self.pixel.1)?;
        writeln!(
            o,
            "  ray origin {:?} direction {:?}",
            self.ray.origin.to_array(),
            self.ray.dir.to_array()
        )?;
        match (&self.hit, &self.surface) {
            (Some(h), Some(s)) => {
                writeln!(
                    o,
                    "  hit t = {} triangle {} barycentrics [{}, {}, {}]",
                    h.t, h.prim, h.bary[0], h.bary[1], h.bary[2]
                )?;
                writeln!(o, "  position {:?}", s.position.to_array())?;
                writeln!(
                    o,
                    "  normal {:?} (facing the ray origin)",
                    s.normal.to_array()
                )?;
                writeln!(o, "  reflectance k {:?}", s.albedo.to_array())?;
                for (i, (term, l)) in self.light_terms.iter().zip(lights).enumerate() {
                    match l.kind {
                        LightKind::Directional { direction } => writeln!(
                            o,
                            "  light {i} directional along {:?} irradiance {:?}: {:?}",
                            direction.to_array(),
                            l.power.to_array(),
                            term.to_array()
                        )?,
                        _ => writeln!(
                            o,
                            "  light {i} at {:?} power {:?}: {:?}",
                            l.position.to_array(),
                            l.power.to_array(),
                            term.to_array()
                        )?,
                    }
                }
            }
            _ => writeln!(o, "  miss: background")?,
        }
        writeln!(o, "  radiance {:?}", self.radiance.to_array())
    }
}

/// The CPU ray caster. Give it a scene with [`RayTracer::set_scene`], then render.
pub struct RayTracer {
    preset: BvhPreset,
    geom: Option<PackedScene>,
    /// The last thread pool used, kept so repeated renders do not start threads each time.
    pool: Mutex<Option<Arc<rayon::ThreadPool>>>,
}

impl Default for RayTracer {
    fn default() -> Self {
        Self::new()
    }
}

impl RayTracer {
    pub fn new() -> Self {
        Self::with_preset(BvhPreset::Fast)
    }

    /// A ray tracer whose BVH is built with `preset`.
    pub fn with_preset(preset: BvhPreset) -> Self {
        RayTracer {
            preset,
            geom: None,
            pool: Mutex::new(None),
        }
    }

    /// Prepares `scene` (builds the BVH); returns the triangle count.
    pub fn set_scene(&mut self, scene: &Scene) -> usize {
        self.geom = Some(PackedScene::new(scene, self.preset));
        scene.triangles.len()
    }

    /// Uses already prepared geometry (shared with another engine).
    pub fn set_geometry(&mut self, geom: PackedScene) -> usize {
        let n = geom.scene_triangles;
        self.geom = Some(geom);
        n
    }

    pub fn geometry(&self) -> Option<&PackedScene> {
        self.geom.as_ref()
    }

    fn geom(&self) -> Result<&PackedScene> {
        self.geom
            .as_ref()
            .ok_or_else(|| Error::Invalid("no scene set on the ray tracer".into()))
    }

    /// Renders the image (or, with `pixel`, only that pixel; the rest stay black).
    pub fn render(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        pixel: Option<(u32, u32)>,
    ) -> Result<RadianceImage> {
        self.render_with_progress(settings, camera, pixel, &|_| {})
    }

    /// As [`RayTracer::render`], calling `progress(pixels_done)` after each tile.
    pub fn render_with_progress(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        pixel: Option<(u32, u32)>,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<RadianceImage> {
        if let Some((x, y)) = pixel {
            settings.validate()?;
            camera.validate().map_err(Error::Invalid)?;
            check_pixel(settings, x, y)?;
            let geom = self.geom()?;
            let frame = camera.frame(settings.width, settings.height);
            let mut image = RadianceImage::new(settings.width, settings.height);
            let i = (y * settings.width + x) as usize;
            image.pixels[i] = trace_pixel(geom, &frame, settings.accel, settings.spp_side(), x, y);
            return Ok(image);
        }
        self.render_cancellable(settings, camera, progress, &AtomicBool::new(false))
    }

    /// Renders the image (or its region), calling `progress(pixels_done)` after each band, and
    /// stops with [`Error::Cancelled`] soon after `cancel` is set (it is looked at before each
    /// 8×8 packet).
    pub fn render_cancellable(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        progress: &(dyn Fn(u64) + Sync),
        cancel: &AtomicBool,
    ) -> Result<RadianceImage> {
        settings.validate()?;
        camera.validate().map_err(Error::Invalid)?;
        let geom = self.geom()?;
        let frame = camera.frame(settings.width, settings.height);
        // Bands of BAND rows of the region (the whole frame by default).
        let r = settings.region();
        let mut image = RadianceImage::new(r.width(), r.height());
        let band_len = (r.width() * BAND) as usize;
        let trace_band = |(i, out): (usize, &mut [Vec3])| {
            let y0 = r.y0 + i as u32 * BAND;
            let y1 = (y0 + BAND).min(r.y1);
            let region = (r.x0, y0, r.x1, y1);
            trace_region_until(
                geom,
                &frame,
                settings.accel,
                settings.spp_side(),
                region,
                out,
                cancel,
            );
            progress(out.len() as u64);
        };
        if settings.threads == 1 {
            image
                .pixels
                .chunks_mut(band_len)
                .enumerate()
                .for_each(trace_band);
        } else {
            self.pool(settings.threads)?.install(|| {
                image
                    .pixels
                    .par_chunks_mut(band_len)
                    // Every band its own job: rayon's default split makes about two pieces per
                    // thread, and a thread that finishes early then has nothing to steal.
                    .with_max_len(1)
                    .enumerate()
                    .for_each(trace_band)
            });
        }
        if cancel.load(Ordering::Relaxed) {
            return Err(Error::Cancelled);
        }
        Ok(image)
    }

    /// Replaces the lights and background of the prepared scene (the BVH stays): a headlight
    /// that follows a moving camera, for example.
    pub fn relight(&mut self, lights: &[Light], background: Vec3) -> Result<()> {
        let geom = self
            .geom
            .as_mut()
            .ok_or_else(|| Error::Invalid("no scene set on the ray tracer".into()))?;
        geom.relight(lights, background);
        Ok(())
    }

    /// A rayon pool of exactly `threads` threads, reused while the count stays the same.
    fn pool(&self, threads: usize) -> Result<Arc<rayon::ThreadPool>> {
        let mut cached = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cached
            .as_ref()
            .filter(|p| p.current_num_threads() == threads)
        {
            return Ok(Arc::clone(p));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Invalid(format!("cannot start {threads} threads: {e}")))?;
        let pool = Arc::new(pool);
        *cached = Some(Arc::clone(&pool));
        Ok(pool)
    }

    /// Radiance along one ray. `bounces_left` is reserved for indirect light; direct-only
    /// shading ignores it.
    pub fn trace_ray(&self, ray: &Ray, accel: Accel, bounces_left: u32) -> Result<Vec3> {
        Ok(trace_ray(self.geom()?, ray, accel, bounces_left))
    }

    /// The full debug trace of one pixel.
    pub fn debug_pixel(
        &self,
        settings: &RenderSettings,
        camera: &Camera,
        x: u32,
        y: u32,
    ) -> Result<PixelTrace> {
        settings.validate()?;
        camera.validate().map_err(Error::Invalid)?;
        check_pixel(settings, x, y)?;
        let geom = self.geom()?;
        let ray = camera.frame(settings.width, settings.height).ray(x, y);
        let hit = geom.closest_hit(&ray, settings.accel);
        let cone = camera.frame(settings.width, settings.height).cone(1);
        let surface = hit.map(|h| shading::surface_point(geom, &h, &ray, cone));
        let light_terms: Vec<Vec3> = match &surface {
            Some(s) => geom
                .lights
                .iter()
                .map(|l| shading::light_term(l, s))
                .collect(),
            None => vec![],
        };
        let radiance = match &surface {
            Some(s) => shading::shade(geom, s),
            None => geom.background,
        };
        Ok(PixelTrace {
            pixel: (x, y),
            ray,
            hit,
            surface,
            light_terms,
            radiance,
        })
    }
}

fn check_pixel(settings: &RenderSettings, x: u32, y: u32) -> Result<()> {
    if x >= settings.width || y >= settings.height {
        return Err(Error::Invalid(format!(
            "pixel ({x}, {y}) is outside the {}x{} image",
            settings.width, settings.height
        )));
    }
    Ok(())
}

/// Traces pixels [x0, x1) × [y0, y1) into `out` (row-major, (x1−x0) wide) with k² stratified
/// samples per pixel (`spp_side` = k): 8×8 packets ([`packet`]), one packet per stratum, their
/// closest hits by the BVH walk or by the exhaustive loop across the lanes.
pub fn trace_region(
    geom: &PackedScene,
    frame: &CameraFrame,
    accel: Accel,
    spp_side: u32,
    region: (u32, u32, u32, u32),
    out: &mut [Vec3],
) {
    trace_region_until(
        geom,
        frame,
        accel,
        spp_side,
        region,
        out,
        &AtomicBool::new(false),
    );
}

/// As [`trace_region`], leaving the rest of `out` untouched once `cancel` is set.
fn trace_region_until(
    geom: &PackedScene,
    frame: &CameraFrame,
    accel: Accel,
    spp_side: u32,
    (x0, y0, x1, y1): (u32, u32, u32, u32),
    out: &mut [Vec3],
    cancel: &AtomicBool,
) {
    let w = (x1 - x0) as usize;
    let k = spp_side.max(1);
    let cone = frame.cone(k);
    let mut rays = Vec::with_capacity(packet::N);
    let mut pix = Vec::with_capacity(packet::N);
    let mut hits = [None; packet::N];
    let mut shaded = [Vec3::ZERO; packet::N];
    let mut sums = [Vec3::ZERO; packet::N];
    let mut shade_lanes = Box::<packet_shade::ShadeLanes>::default();
    for py in (y0..y1).step_by(packet::PH as usize) {
        for px in (x0..x1).step_by(packet::PW as usize) {
            if cancel.load(Ordering::Relaxed) {
                return;
            }
            pix.clear();
            for y in py..(py + packet::PH).min(y1) {
                let row = (y - y0) as usize * w + (px - x0) as usize;
                prefetch(&out[row..row + ((px + packet::PW).min(x1) - px) as usize]);
                for x in px..(px + packet::PW).min(x1) {
                    pix.push((x, y, row + (x - px) as usize));
                }
            }
            sums[..pix.len()].fill(Vec3::ZERO);
            for sy in 0..k {
                for sx in 0..k {
                    let (ox, oy) = (crate::camera::stratum(sx, k), crate::camera::stratum(sy, k));
                    rays.clear();
                    let block = (px, py, (px + packet::PW).min(x1), (py + packet::PH).min(y1));
                    packet::eye_rays(frame, block, (ox, oy), &mut rays);
                    let hits = &mut hits[..rays.len()];
                    packet::closest_hits_with(geom, &rays, hits, accel);
                    let shaded = &mut shaded[..rays.len()];
                    packet_shade::shade(geom, &rays, hits, cone, &mut shade_lanes, shaded);
                    for (s, sum) in shaded.iter().zip(sums.iter_mut()) {
                        *sum += *s;
                    }
                }
            }
            // One sample per pixel needs no division (x / 1 is x), whose latency the band loop
            // waited on pixel after pixel.
            let n = (k * k) as f32;
            for (&(_, _, i), sum) in pix.iter().zip(&sums) {
                out[i] = if k == 1 { *sum } else { *sum / n };
            }
        }
    }
}

/// Asks for the cache lines of `pixels` ahead of their store: the image is larger than the
/// caches, and each packet's store to lines not yet read waited for them (the band loop's
/// hottest instructions, `SYM=trace_region_until ci/perf-cpu.sh`). The packet's walk and
/// shading run in between.
#[inline(always)]
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
fn prefetch(pixels: &[Vec3]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let bytes = std::mem::size_of_val(pixels);
        let p = pixels.as_ptr().cast::<i8>();
        // Every 64 bytes and the last byte: each cache line the pixels touch.
        for off in (0..bytes).step_by(64).chain([bytes.saturating_sub(1)]) {
            // SAFETY: `off` < `bytes` (0 for no pixels), so `add` stays within the slice (or
            // at its start); a prefetch never faults and changes no memory.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.add(off)) };
        }
    }
}

/// The scene triangle hit by each pixel's first stratum (`u32::MAX` for a miss), row-major: what
/// the Vulkan engine reports as its hit ids, for comparing the engines.
pub fn hit_ids(geom: &PackedScene, frame: &CameraFrame, accel: Accel, spp_side: u32) -> Vec<u32> {
    let o = crate::camera::stratum(0, spp_side.max(1));
    (0..frame.height)
        .flat_map(|y| (0..frame.width).map(move |x| (x, y)))
        .map(|(x, y)| {
            geom.closest_hit(&frame.ray_at(x, y, o, o), accel)
                .map_or(u32::MAX, |h| h.prim)
        })
        .collect()
}

/// Radiance of pixel (x, y): the mean of its k² stratified samples (`spp_side` = k).
#[inline]
pub fn trace_pixel(
    geom: &PackedScene,
    frame: &CameraFrame,
    accel: Accel,
    spp_side: u32,
    x: u32,
    y: u32,
) -> Vec3 {
    let k = spp_side.max(1);
    let cone = frame.cone(k);
    let mut sum = Vec3::ZERO;
    for sy in 0..k {
        for sx in 0..k {
            let r = frame.ray_at(
                x,
                y,
                crate::camera::stratum(sx, k),
                crate::camera::stratum(sy, k),
            );
            sum += radiance(geom, &r, geom.closest_hit(&r, accel).as_ref(), cone);
        }
    }
    sum / (k * k) as f32
}

/// Shading of a hit by a ray of footprint `cone`, or the background for a miss.
#[inline]
fn radiance(geom: &PackedScene, ray: &Ray, hit: Option<&Hit>, cone: RayCone) -> Vec3 {
    match hit {
        Some(h) => shading::shade(geom, &shading::surface_point(geom, h, ray, cone)),
        None => geom.background,
    }
}

/// Radiance along `ray`: direct light at the closest hit, or the background. A lone ray has no
/// footprint: textures are read at level 0.
#[inline]
pub fn trace_ray(geom: &PackedScene, ray: &Ray, accel: Accel, _bounces_left: u32) -> Vec3 {
    radiance(
        geom,
        ray,
        geom.closest_hit(ray, accel).as_ref(),
        RayCone::POINT,
    )
}
