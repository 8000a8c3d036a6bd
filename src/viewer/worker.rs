//! The viewer's background work, so that the UI thread never waits: scene loading (one thread
//! per load), and one render thread that owns the engines and takes jobs from slots that hold
//! only the newest job of each kind — a preview frame that is not started yet is replaced,
//! never queued, and one in progress is cancelled when the camera moves again.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use glam::Vec3;

use super::catalog::SceneSource;
use crate::accel::bvh::BvhPreset;
use crate::camera::Camera;
use crate::cpu::RayTracer;
use crate::error::Error;
use crate::geometry::Bounds;
use crate::gpu::{GpuEngine, GpuOptions};
use crate::image::RadianceImage;
use crate::packed::{PackedBytes, PackedScene};
use crate::scene::{LoadOptions, Scene};
use crate::settings::RenderSettings;

/// What the viewer keeps of a loaded scene (the triangles live in the engines only).
#[derive(Clone, Debug)]
pub struct SceneInfo {
    pub source: SceneSource,
    pub triangles: usize,
    pub bytes: PackedBytes,
    /// The scene's own lights (empty: the renders use the headlight).
    pub lights: Vec<crate::scene::Light>,
    pub cameras: Vec<Camera>,
    pub bounds: Bounds,
    pub background: Vec3,
    pub warnings: Vec<String>,
    pub load_seconds: f64,
    pub build_seconds: f64,
}

/// A loaded scene with its BVH built, ready for the render thread.
pub struct Prepared {
    pub info: SceneInfo,
    pub geom: PackedScene,
}

/// Loads and prepares a scene: what the viewer's loading threads run. The error is the
/// loader's one line (it names the file and the element).
pub fn prepare(source: &SceneSource, options: &LoadOptions) -> Result<Prepared, String> {
    let t0 = Instant::now();
    let scene = match source {
        SceneSource::CornellBox => Scene::cornell_box(),
        SceneSource::File(p) => Scene::load_with(p, options).map_err(|e| e.to_string())?,
    };
    let load_seconds = t0.elapsed().as_secs_f64();
    // The same build as `eyerays render`'s defaults, so a copied command gives the same image.
    let geom = PackedScene::new_filtered(&scene, BvhPreset::Fast, options.texture_filter);
    Ok(Prepared {
        info: SceneInfo {
            source: source.clone(),
            triangles: scene.triangles.len(),
            bytes: geom.bytes(),
            lights: scene.lights.clone(),
            cameras: scene.cameras.clone(),
            bounds: scene.bounds(),
            background: scene.background,
            warnings: scene.warnings.clone(),
            load_seconds,
            build_seconds: geom.build_seconds,
        },
        geom,
    })
}

/// Which engine renders a job.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EngineChoice {
    Cpu,
    Vulkan,
}

/// One image to render.
#[derive(Clone)]
pub struct Job {
    pub settings: RenderSettings,
    pub camera: Camera,
    pub engine: EngineChoice,
    pub background: Vec3,
    /// Pixels done so far (the CPU engine counts bands as they finish).
    pub progress: Arc<AtomicU64>,
    pub cancel: Arc<AtomicBool>,
    /// Identifies the job in its reply.
    pub id: u64,
}

impl Job {
    pub fn new(
        settings: RenderSettings,
        camera: Camera,
        engine: EngineChoice,
        background: Vec3,
        id: u64,
    ) -> Job {
        Job {
            settings,
            camera,
            engine,
            background,
            progress: Arc::default(),
            cancel: Arc::default(),
            id,
        }
    }
}

/// A finished image.
pub struct Frame {
    pub id: u64,
    pub image: RadianceImage,
    /// Wall-clock seconds of the render call.
    pub seconds: f64,
    /// The engine that made it, as shown on the result ("cpu", or the Vulkan device's name).
    pub engine_label: String,
}

/// What the render thread sends back.
pub enum Reply {
    /// The scene with this sequence number is in the engines.
    SceneReady(u64),
    Preview(Result<Frame, (u64, String)>),
    Final(Result<Frame, (u64, String)>),
    /// The text of a pixel trace (as `eyerays render --pixel` prints it), or an error.
    Trace(u64, Result<String, String>),
    /// The Vulkan devices found (names), or why there are none.
    Devices(Result<Vec<String>, String>),
}

/// A pixel to trace with the CPU engine.
#[derive(Clone)]
pub struct TraceJob {
    pub settings: RenderSettings,
    pub camera: Camera,
    pub pixel: (u32, u32),
    pub background: Vec3,
    pub id: u64,
}

#[derive(Default)]
struct Slots {
    scene: Option<(u64, Box<Prepared>)>,
    final_render: Option<Job>,
    trace: Option<TraceJob>,
    preview: Option<Job>,
    quit: bool,
}

/// The handle to the render thread; dropping it stops the thread after its current job.
pub struct RenderThread {
    shared: Arc<(Mutex<Slots>, Condvar)>,
    handle: Option<std::thread::JoinHandle<()>>,
    /// The preview job in progress, to cancel when a newer one comes.
    running_preview: Arc<Mutex<Option<Arc<AtomicBool>>>>,
}

/// Locks a mutex whose holder may have panicked (the slots stay consistent either way).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl RenderThread {
    /// Starts the render thread. `reply` receives every result; `wake` is called after each
    /// (the UI's request for a repaint).
    pub fn start(
        gpu_options: GpuOptions,
        reply: std::sync::mpsc::Sender<Reply>,
        wake: Arc<dyn Fn() + Send + Sync>,
    ) -> RenderThread {
        let shared: Arc<(Mutex<Slots>, Condvar)> = Arc::default();
        let running_preview: Arc<Mutex<Option<Arc<AtomicBool>>>> = Arc::default();
        let handle = {
            let shared = Arc::clone(&shared);
            let running = Arc::clone(&running_preview);
            std::thread::Builder::new()
                .name("eyerays-render".into())
                .spawn(move || {
                    let mut w = Worker::new(gpu_options);
                    let send = |r: Reply| {
                        let _ = reply.send(r);
                        wake();
                    };
                    send(Reply::Devices(w.devices()));
                    loop {
                        let slots = {
                            let (m, cv) = &*shared;
                            let mut s = lock(m);
                            while !s.quit
                                && s.scene.is_none()
                                && s.final_render.is_none()
                                && s.trace.is_none()
                                && s.preview.is_none()
                            {
                                s = cv.wait(s).unwrap_or_else(|e| e.into_inner());
                            }
                            if s.quit {
                                return;
                            }
                            // One job per wake, in this order of priority.
                            if let Some(sc) = s.scene.take() {
                                Work::Scene(sc)
                            } else if let Some(j) = s.final_render.take() {
                                Work::Final(j)
                            } else if let Some(t) = s.trace.take() {
                                Work::Trace(t)
                            } else {
                                let j = s.preview.take().expect("one slot is full");
                                *lock(&running) = Some(Arc::clone(&j.cancel));
                                Work::Preview(j)
                            }
                        };
                        match slots {
                            Work::Scene((seq, p)) => {
                                w.set_scene(*p);
                                send(Reply::SceneReady(seq));
                            }
                            Work::Final(j) => {
                                let r = guarded(&mut w, j.id, |w| w.render(&j));
                                send(Reply::Final(r));
                            }
                            Work::Trace(t) => {
                                let r =
                                    guarded(&mut w, t.id, |w| w.trace(&t).map_err(|e| (t.id, e)));
                                send(Reply::Trace(t.id, r.map_err(|(_, e)| e)));
                            }
                            Work::Preview(j) => {
                                let r = guarded(&mut w, j.id, |w| w.render(&j));
                                *lock(&running) = None;
                                // A cancelled preview is reported too (as the error
                                // CANCELLED), so the UI asks again when nothing replaced it.
                                send(Reply::Preview(r));
                            }
                        }
                    }
                })
                .expect("the render thread starts")
        };
        RenderThread {
            shared,
            handle: Some(handle),
            running_preview,
        }
    }

    fn put(&self, f: impl FnOnce(&mut Slots)) {
        let (m, cv) = &*self.shared;
        f(&mut lock(m));
        cv.notify_one();
    }

    /// Hands a prepared scene to the engines (it replaces the current one when its turn comes).
    pub fn set_scene(&self, seq: u64, p: Prepared) {
        self.put(|s| s.scene = Some((seq, Box::new(p))));
    }

    /// Asks for a preview frame: replaces a waiting one and cancels the one in progress.
    pub fn preview(&self, job: Job) {
        // Under the slots' lock, as the render thread takes a job and marks it running, so a
        // preview taken just now is seen and cancelled.
        self.put(|s| {
            self.cancel_running_preview();
            s.preview = Some(job);
        });
    }

    fn cancel_running_preview(&self) {
        if let Some(c) = lock(&self.running_preview).as_ref() {
            c.store(true, Ordering::Relaxed);
        }
    }

    /// Asks for a full render (cancel it with its job's `cancel` flag). A preview in progress
    /// is cancelled: the render goes first.
    pub fn render(&self, job: Job) {
        self.put(|s| {
            self.cancel_running_preview();
            s.final_render = Some(job);
        });
    }

    pub fn trace(&self, job: TraceJob) {
        self.put(|s| s.trace = Some(job));
    }
}

impl Drop for RenderThread {
    fn drop(&mut self) {
        self.put(|s| {
            self.cancel_running_preview();
            s.quit = true;
            if let Some(j) = &s.final_render {
                j.cancel.store(true, Ordering::Relaxed);
            }
        });
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Runs a job, turning a panic in it into that job's error (the window then shows it instead of
/// waiting forever); the Vulkan engine, perhaps left half-way, is started afresh next time.
fn guarded<T>(
    w: &mut Worker,
    id: u64,
    job: impl FnOnce(&mut Worker) -> Result<T, (u64, String)>,
) -> Result<T, (u64, String)> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(w))) {
        Ok(r) => r,
        Err(p) => {
            w.gpu = None;
            w.gpu_has_scene = false;
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            Err((id, format!("internal error in the render thread: {what}")))
        }
    }
}

enum Work {
    Scene((u64, Box<Prepared>)),
    Final(Job),
    Trace(TraceJob),
    Preview(Job),
}

/// The error text of a cancelled job.
pub const CANCELLED: &str = "cancelled";

/// The engines and the scene they hold, on the render thread.
struct Worker {
    cpu: RayTracer,
    gpu_options: GpuOptions,
    /// The Vulkan engine once asked for (or why it could not start).
    gpu: Option<Result<GpuEngine, String>>,
    /// Whether the current scene is uploaded to `gpu`.
    gpu_has_scene: bool,
    /// The scene's own lights and centre (for the headlight).
    lights: Vec<crate::scene::Light>,
    centre: Vec3,
}

impl Worker {
    fn new(gpu_options: GpuOptions) -> Worker {
        Worker {
            cpu: RayTracer::new(),
            gpu_options,
            gpu: None,
            gpu_has_scene: false,
            lights: vec![],
            centre: Vec3::ZERO,
        }
    }

    fn devices(&self) -> Result<Vec<String>, String> {
        match crate::gpu::list_devices(self.gpu_options.vulkan_library.as_deref()) {
            Ok(d) if d.is_empty() => Err("no Vulkan device found".into()),
            Ok(d) => Ok(d
                .into_iter()
                .map(|d| format!("{}: {}", d.index, d.name))
                .collect()),
            Err(e) => Err(e.to_string()),
        }
    }

    fn set_scene(&mut self, p: Prepared) {
        self.lights = p.info.lights;
        self.centre = p.info.bounds.center();
        self.gpu_has_scene = false;
        self.cpu.set_geometry(p.geom);
    }

    /// The lights for a camera: the scene's, or the headlight at its eye.
    fn lights_for(&self, camera: &Camera) -> Vec<crate::scene::Light> {
        crate::scene::lights_or_headlight(&self.lights, camera.eye, self.centre)
    }

    fn render(&mut self, job: &Job) -> Result<Frame, (u64, String)> {
        let err = |e: Error| {
            (
                job.id,
                match e {
                    Error::Cancelled => CANCELLED.to_string(),
                    e => e.to_string(),
                },
            )
        };
        let lights = self.lights_for(&job.camera);
        match job.engine {
            EngineChoice::Cpu => {
                self.cpu.relight(&lights, job.background).map_err(err)?;
                let t = Instant::now();
                let progress = |n| {
                    job.progress.fetch_add(n, Ordering::Relaxed);
                };
                let image = self
                    .cpu
                    .render_cancellable(&job.settings, &job.camera, &progress, &job.cancel)
                    .map_err(err)?;
                Ok(Frame {
                    id: job.id,
                    image,
                    seconds: t.elapsed().as_secs_f64(),
                    engine_label: "cpu".into(),
                })
            }
            EngineChoice::Vulkan => {
                let opts = self.gpu_options.clone();
                let gpu = self
                    .gpu
                    .get_or_insert_with(|| GpuEngine::new(&opts).map_err(|e| e.to_string()));
                let g = gpu.as_mut().map_err(|e| (job.id, e.clone()))?;
                if !self.gpu_has_scene {
                    let geom = self
                        .cpu
                        .geometry()
                        .ok_or_else(|| (job.id, "no scene loaded".to_string()))?;
                    g.set_scene_prepared(geom, job.settings.accel)
                        .map_err(err)?;
                    self.gpu_has_scene = true;
                }
                g.relight(&lights, job.background).map_err(err)?;
                g.prepare(job.settings.accel).map_err(err)?;
                let t = Instant::now();
                let r = g
                    .render_cancellable(&job.settings, &job.camera, &job.cancel)
                    .map_err(err)?;
                job.progress
                    .store(job.settings.pixel_count(), Ordering::Relaxed);
                Ok(Frame {
                    id: job.id,
                    image: r.image,
                    seconds: t.elapsed().as_secs_f64(),
                    engine_label: g.device_info().name.clone(),
                })
            }
        }
    }

    fn trace(&mut self, t: &TraceJob) -> Result<String, String> {
        let lights = self.lights_for(&t.camera);
        self.cpu
            .relight(&lights, t.background)
            .map_err(|e| e.to_string())?;
        let (x, y) = t.pixel;
        let trace = self
            .cpu
            .debug_pixel(&t.settings, &t.camera, x, y)
            .map_err(|e| e.to_string())?;
        Ok(trace.describe(&lights))
    }
}
