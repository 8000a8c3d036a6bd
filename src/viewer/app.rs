//! The viewer's window: controls on the left, the live preview in the middle, the last result
//! in its own window. Everything slow runs on the threads of `worker.rs`; a frame of the UI
//! only polls their replies, draws and hands out jobs.

use std::collections::VecDeque;

use eframe::egui;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egui::{Color32, Key, PointerButton, Sense, TextureHandle, TextureOptions, Vec2};
use glam::Vec3;

use super::catalog::{self, SceneSource};
use super::command::RenderRecipe;
use super::navigation::ViewCamera;
use super::worker::{
    self, EngineChoice, Frame, Job, Prepared, RenderThread, Reply, SceneInfo, TraceJob,
};
use super::ViewerOptions;
use crate::camera::Camera;
use crate::gpu::DeviceSelector;
use crate::image::{Display, RadianceImage, ToneMap};
use crate::settings::{Accel, RenderSettings, NAMED_RESOLUTIONS};

/// The camera counts as moving for this long after its last change: previews stay at the
/// reduced resolution until then.
const SETTLE: Duration = Duration::from_millis(120);
/// The widest full-resolution preview; the preview while moving is half of it each way.
const PREVIEW_MAX_WIDTH: u32 = 640;
/// Samples per pixel offered for renders.
const SPP_CHOICES: [u32; 5] = [1, 4, 9, 16, 64];

/// What a preview frame depends on: a new frame is asked for when this changes.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PreviewKey {
    scene: u64,
    camera: ViewCamera,
    size: (u32, u32),
    engine: EngineChoice,
    accel: Accel,
    threads: usize,
    background: [f32; 3],
}

/// The last finished render, shown in the result window.
pub struct RenderResult {
    pub image: Arc<RadianceImage>,
    pub seconds: f64,
    pub recipe: RenderRecipe,
    pub engine_label: String,
    texture: TextureHandle,
    /// 0: fit the window; else screen points per image pixel.
    zoom: f32,
    /// The pixel last clicked, marked on the image.
    pub marked: Option<(u32, u32)>,
    /// Where the image was drawn in the last frame (for tests that click a pixel).
    pub drawn: Option<egui::Rect>,
    /// The scene it was rendered from (a trace needs that scene in the engines).
    scene_seq: u64,
}

/// A render in progress.
struct Running {
    job: Job,
    recipe: RenderRecipe,
    started: Instant,
    scene_seq: u64,
}

/// The viewer's state: what the window shows and what its controls are set to.
pub struct ViewerApp {
    options: ViewerOptions,
    pub catalog: Vec<SceneSource>,
    /// The scene on screen (the previous one stays while a new one loads or fails).
    pub scene: Option<SceneInfo>,
    /// The sequence number of the last load asked for, and of the scene on screen.
    scene_seq: u64,
    shown_seq: u64,
    loading: Option<(u64, SceneSource, bool)>,
    load_tx: Sender<(u64, Result<Prepared, String>)>,
    load_rx: Receiver<(u64, Result<Prepared, String>)>,
    open_tx: Sender<PathBuf>,
    open_rx: Receiver<PathBuf>,
    /// The last error (loading, rendering, saving), shown until the next success.
    pub error: Option<String>,
    /// A one-line note (saved files, copied commands).
    pub status: String,

    pub camera: ViewCamera,
    moving_until: Instant,
    pub resolution: (u32, u32),
    pub engine: EngineChoice,
    pub accel: Accel,
    pub multithreaded: bool,
    pub threads: usize,
    pub spp: u32,
    pub background: [f32; 3],
    /// Exposure and tone curve of what the window shows and PNG saves.
    pub display: Display,
    /// The Vulkan devices, or why there are none (`None` until the render thread has looked).
    pub devices: Option<Result<Vec<String>, String>>,
    device: usize,

    render: RenderThread,
    replies: Receiver<Reply>,
    /// The UI's context, known from the first frame on: the worker threads wake it.
    ctx_slot: Arc<Mutex<Option<egui::Context>>>,
    job_seq: u64,

    preview_texture: Option<TextureHandle>,
    preview_have: Option<PreviewKey>,
    preview_inflight: Option<(u64, PreviewKey)>,
    preview_done: VecDeque<Instant>,
    /// Mrays/s of the last preview frame.
    pub preview_mrays: f64,
    /// The preview frame on screen, and the display its texture was made with.
    preview_image: Option<RadianceImage>,
    shown_display: Display,

    running: Option<Running>,
    pub result: Option<RenderResult>,
    /// The last pixel trace (as `eyerays render --pixel` prints it).
    pub trace: Option<String>,
    pub save_path: String,
    /// The last command line made by "Copy as command".
    pub command: Option<String>,
    /// A save in progress: its path and where its outcome arrives.
    pending_save: Option<(PathBuf, Receiver<Result<(), String>>)>,
}

fn spawn_named(name: &str, f: impl FnOnce() + Send + 'static) {
    // A thread that cannot start leaves its job undone; the UI shows nothing new, no panic.
    let _ = std::thread::Builder::new().name(name.into()).spawn(f);
}

impl ViewerApp {
    pub fn new(options: ViewerOptions) -> ViewerApp {
        let ctx_slot: Arc<Mutex<Option<egui::Context>>> = Arc::default();
        let (reply_tx, replies) = channel();
        let render = RenderThread::start(options.gpu.clone(), reply_tx, waker(&ctx_slot));
        let (load_tx, load_rx) = channel();
        let (open_tx, open_rx) = channel();
        let catalog = catalog::scan(&options.scene_dirs);
        let first = match &options.scene {
            Some(p) => SceneSource::File(p.clone()),
            None => SceneSource::CornellBox,
        };
        let threads = options.threads.max(1);
        let mut app = ViewerApp {
            catalog,
            scene: None,
            scene_seq: 0,
            shown_seq: 0,
            loading: None,
            load_tx,
            load_rx,
            open_tx,
            open_rx,
            error: None,
            status: String::new(),
            camera: ViewCamera::from_camera(&Camera::new(Vec3::Z, Vec3::ZERO, Vec3::Y, 45.0)),
            moving_until: Instant::now(),
            resolution: (640, 400),
            engine: options.engine,
            accel: Accel::Bvh,
            multithreaded: threads > 1,
            threads,
            spp: 1,
            background: [0.0; 3],
            display: Display::default(),
            devices: None,
            device: 0,
            render,
            replies,
            ctx_slot,
            job_seq: 0,
            preview_texture: None,
            preview_have: None,
            preview_inflight: None,
            preview_done: VecDeque::new(),
            preview_mrays: 0.0,
            preview_image: None,
            shown_display: Display::default(),
            running: None,
            result: None,
            trace: None,
            save_path: "eyerays.png".into(),
            command: None,
            pending_save: None,
            options,
        };
        app.load(first, false);
        app
    }

    /// Starts loading `source` in the background; `keep_camera` for a reload.
    pub fn load(&mut self, source: SceneSource, keep_camera: bool) {
        self.scene_seq += 1;
        let seq = self.scene_seq;
        self.loading = Some((seq, source.clone(), keep_camera));
        let tx = self.load_tx.clone();
        let options = self.options.load.clone();
        let wake = waker(&self.ctx_slot);
        spawn_named("eyerays-load", move || {
            let _ = tx.send((seq, worker::prepare(&source, &options)));
            wake();
        });
    }

    /// Re-reads the current scene from disk, keeping the camera.
    pub fn reload(&mut self) {
        if let Some(s) = &self.scene {
            self.load(s.source.clone(), true);
        }
    }

    /// Whether a scene is loading.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// Whether a render started with the Render button is running.
    pub fn is_rendering(&self) -> bool {
        self.running.is_some()
    }

    /// The settings of the Render button.
    pub fn settings(&self) -> RenderSettings {
        let threads = if self.multithreaded { self.threads } else { 1 };
        RenderSettings::new(self.resolution.0, self.resolution.1, threads, self.accel)
            .with_spp(self.spp)
    }

    fn background(&self) -> Vec3 {
        Vec3::from(self.background)
    }

    /// The render recipe for the current controls.
    pub fn recipe(&self) -> RenderRecipe {
        let bg = self.background();
        RenderRecipe {
            scene: self
                .scene
                .as_ref()
                .and_then(|s| s.source.path().map(Path::to_path_buf)),
            camera: self.camera,
            settings: self.settings(),
            engine: self.engine,
            background: match &self.scene {
                Some(s) if s.background == bg => None,
                _ => Some(bg),
            },
            display: self.display,
            load: self.options.load.clone(),
        }
    }

    fn next_id(&mut self) -> u64 {
        self.job_seq += 1;
        self.job_seq
    }

    /// Starts a render of the current view at the chosen resolution and settings.
    pub fn start_render(&mut self) {
        if self.running.is_some() || self.scene.is_none() {
            return;
        }
        let recipe = self.recipe();
        let id = self.next_id();
        let job = Job::new(
            recipe.settings,
            self.camera.camera(),
            self.engine,
            self.background(),
            id,
        );
        self.render.render(job.clone());
        self.running = Some(Running {
            job,
            recipe,
            started: Instant::now(),
            scene_seq: self.shown_seq,
        });
    }

    pub fn cancel_render(&mut self) {
        if let Some(r) = &self.running {
            r.job.cancel.store(true, Ordering::Relaxed);
        }
    }

    /// Traces pixel (x, y) of the result (the same camera and settings), marking it.
    pub fn trace_pixel(&mut self, x: u32, y: u32) {
        let Some(r) = &mut self.result else { return };
        if r.scene_seq != self.shown_seq {
            self.status =
                "the scene has changed since this render: render again to trace it".into();
            return;
        }
        r.marked = Some((x, y));
        let job = TraceJob {
            settings: r.recipe.settings,
            camera: r.recipe.camera.camera(),
            pixel: (x, y),
            background: r
                .recipe
                .background
                .or(self.scene.as_ref().map(|s| s.background))
                .unwrap_or(Vec3::ZERO),
            id: 0,
        };
        self.trace = None;
        self.render.trace(job);
    }

    /// Writes the result to `path` (PNG or EXR by its extension) on a background thread;
    /// `status` or `error` tells how it went.
    pub fn save_result(&mut self, path: PathBuf) {
        let Some(r) = &self.result else { return };
        let image = Arc::clone(&r.image);
        let identity = crate::tiles::Identity::default()
            .with("command", r.recipe.command_line(&path))
            .with("engine", &r.engine_label);
        let frame = (image.width, image.height);
        let display = self.display;
        let (tx, rx) = channel();
        let wake = waker(&self.ctx_slot);
        let p = path.clone();
        spawn_named("eyerays-save", move || {
            let result = crate::image::OutputFormat::from_path(&p).and_then(|f| match f {
                crate::image::OutputFormat::Png => image.save_with(&p, &display),
                crate::image::OutputFormat::Exr => crate::tiles::write_exr(
                    &p,
                    &image,
                    crate::settings::Region::full(frame.0, frame.1),
                    frame,
                    &identity,
                ),
            });
            let _ = tx.send(result.map_err(|e| e.to_string()));
            wake();
        });
        self.pending_save = Some((path, rx));
    }

    /// The command line that reproduces the result, writing `save_path`; also put on the
    /// clipboard by the button.
    pub fn command_for_result(&self) -> Option<String> {
        self.result
            .as_ref()
            .map(|r| r.recipe.command_line(Path::new(&self.save_path)))
    }

    /// Preview frames finished in the last second.
    pub fn preview_fps(&self) -> usize {
        self.preview_done.len()
    }

    /// Takes every reply that has arrived.
    fn poll(&mut self, ctx: &egui::Context) {
        while let Ok((seq, result)) = self.load_rx.try_recv() {
            let Some((want, source, keep)) = self.loading.clone() else {
                continue;
            };
            if seq != want {
                continue;
            }
            self.loading = None;
            match result {
                Ok(p) => {
                    if !keep || self.scene.is_none() {
                        self.camera = ViewCamera::from_camera(
                            &p.info
                                .cameras
                                .first()
                                .copied()
                                .unwrap_or_else(|| Camera::framing(&p.info.bounds)),
                        );
                        self.background = p.info.background.to_array();
                    }
                    if !self.catalog.contains(&source) {
                        self.catalog.push(source);
                    }
                    self.error = None;
                    self.status = match p.info.warnings.len() {
                        0 => String::new(),
                        n => format!("{n} warning(s): {}", p.info.warnings.join("; ")),
                    };
                    self.scene = Some(p.info.clone());
                    self.shown_seq = seq;
                    self.render.set_scene(seq, p);
                    self.preview_have = None;
                    self.preview_inflight = None;
                }
                Err(e) => self.error = Some(e),
            }
        }
        while let Ok(path) = self.open_rx.try_recv() {
            self.load(SceneSource::File(path), false);
        }
        if let Some((path, rx)) = &self.pending_save {
            if let Ok(r) = rx.try_recv() {
                match r {
                    Ok(()) => self.status = format!("saved {}", path.display()),
                    Err(e) => self.error = Some(e),
                }
                self.pending_save = None;
            }
        }
        while let Ok(reply) = self.replies.try_recv() {
            match reply {
                Reply::SceneReady(_) => {}
                Reply::Devices(d) => self.devices = Some(d),
                Reply::Preview(r) => self.take_preview(ctx, r),
                Reply::Final(r) => self.take_final(ctx, r),
                Reply::Trace(_, t) => match t {
                    Ok(t) => self.trace = Some(t),
                    Err(e) => self.error = Some(e),
                },
            }
        }
    }

    fn take_preview(&mut self, ctx: &egui::Context, r: Result<Frame, (u64, String)>) {
        let Some((id, key)) = self.preview_inflight else {
            return;
        };
        match r {
            Ok(f) if f.id == id => {
                self.preview_inflight = None;
                self.preview_have = Some(key);
                self.preview_mrays = f.image.pixels.len() as f64 / f.seconds.max(1e-9) / 1e6;
                let now = Instant::now();
                self.preview_done.push_back(now);
                let image = color_image(&f.image, &self.display);
                self.preview_image = Some(f.image);
                match &mut self.preview_texture {
                    Some(t) => t.set(image, TextureOptions::NEAREST),
                    None => {
                        self.preview_texture =
                            Some(ctx.load_texture("preview", image, TextureOptions::NEAREST))
                    }
                }
            }
            Err((eid, e)) if eid == id && e == worker::CANCELLED => {
                // Cancelled for a render: asked for again on the next frame.
                self.preview_inflight = None;
            }
            Err((eid, e)) if eid == id => {
                self.preview_inflight = None;
                // Shown once; the same key is not asked for again until something changes.
                self.preview_have = Some(key);
                self.error = Some(e);
            }
            _ => {}
        }
    }

    fn take_final(&mut self, ctx: &egui::Context, r: Result<Frame, (u64, String)>) {
        let Some(running) = self.running.take() else {
            return;
        };
        match r {
            Ok(f) => {
                let texture = ctx.load_texture(
                    "result",
                    color_image(&f.image, &self.display),
                    TextureOptions::NEAREST,
                );
                self.result = Some(RenderResult {
                    image: Arc::new(f.image),
                    seconds: f.seconds,
                    recipe: running.recipe,
                    engine_label: f.engine_label,
                    texture,
                    zoom: 0.0,
                    marked: None,
                    drawn: None,
                    scene_seq: running.scene_seq,
                });
                self.trace = None;
                self.error = None;
            }
            Err((_, e)) if e == worker::CANCELLED => self.status = "render cancelled".into(),
            Err((_, e)) => self.error = Some(e),
        }
    }

    /// The preview size for the chosen resolution: at most PREVIEW_MAX_WIDTH wide at rest,
    /// half of that each way while the camera moves.
    pub fn preview_size(&self, moving: bool) -> (u32, u32) {
        let (w, h) = self.resolution;
        let scale = (PREVIEW_MAX_WIDTH as f64 / w as f64).min(1.0);
        let (mut pw, mut ph) = (
            ((w as f64 * scale).round() as u32).max(1),
            ((h as f64 * scale).round() as u32).max(1),
        );
        if moving {
            pw = (pw / 2).max(1);
            ph = (ph / 2).max(1);
        }
        (pw, ph)
    }

    /// Asks for a preview frame when the one on screen (or on its way) is not the one wanted.
    fn request_preview(&mut self) {
        if self.scene.is_none() {
            return;
        }
        let moving = Instant::now() < self.moving_until;
        let key = PreviewKey {
            scene: self.shown_seq,
            camera: self.camera,
            size: self.preview_size(moving),
            engine: self.engine,
            accel: self.accel,
            threads: if self.multithreaded { self.threads } else { 1 },
            background: self.background,
        };
        if self.preview_have == Some(key) || self.preview_inflight.map(|(_, k)| k) == Some(key) {
            return;
        }
        let id = self.next_id();
        let settings = RenderSettings::new(key.size.0, key.size.1, key.threads, key.accel);
        let job = Job::new(
            settings,
            key.camera.camera(),
            key.engine,
            self.background(),
            id,
        );
        self.render.preview(job);
        self.preview_inflight = Some((id, key));
    }

    fn camera_moved(&mut self) {
        self.moving_until = Instant::now() + SETTLE;
    }

    /// One frame of the UI.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        {
            let mut slot = self.ctx_slot.lock().unwrap_or_else(|e| e.into_inner());
            if slot.is_none() {
                *slot = Some(ctx.clone());
            }
        }
        self.poll(&ctx);
        let now = Instant::now();
        while self
            .preview_done
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.preview_done.pop_front();
        }
        self.dropped_files(&ctx);

        egui::Panel::left("controls")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::CentralPanel::default().show(ui, |ui| self.preview(ui));
        self.refresh_display();
        self.result_window(&ctx);

        self.request_preview();
        // Keep frames coming while something is on its way or the camera settles; otherwise
        // the window sleeps until an input or a worker wakes it.
        if self.preview_inflight.is_some()
            || self.running.is_some()
            || self.loading.is_some()
            || Instant::now() < self.moving_until + Duration::from_millis(20)
        {
            ctx.request_repaint_after(Duration::from_millis(15));
        }
    }

    fn dropped_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|i| i.raw.dropped_files.clone());
        if let Some(p) = dropped.first().map(|f| f.path().to_path_buf()) {
            self.load(SceneSource::File(p), false);
        }
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("eyerays");
        self.scene_controls(ui);
        ui.separator();
        self.camera_controls(ui);
        ui.separator();
        self.settings_controls(ui);
        ui.separator();
        self.render_controls(ui);
        if let Some(e) = &self.error {
            ui.separator();
            ui.colored_label(Color32::from_rgb(230, 80, 80), format!("Error: {e}"));
        }
        if !self.status.is_empty() {
            ui.label(&self.status);
        }
    }

    fn scene_controls(&mut self, ui: &mut egui::Ui) {
        let current = self
            .scene
            .as_ref()
            .map(|s| s.source.label())
            .unwrap_or_else(|| "(none)".into());
        let mut chosen = None;
        egui::ComboBox::from_label("Scene")
            .selected_text(current)
            .show_ui(ui, |ui| {
                for s in &self.catalog {
                    let selected = self.scene.as_ref().is_some_and(|c| &c.source == s);
                    if ui.selectable_label(selected, s.label()).clicked() {
                        chosen = Some(s.clone());
                    }
                }
            });
        if let Some(s) = chosen {
            self.load(s, false);
        }
        ui.horizontal(|ui| {
            if ui.button("Open…").clicked() {
                let tx = self.open_tx.clone();
                let wake = waker(&self.ctx_slot);
                spawn_named("eyerays-open", move || {
                    if let Some(p) = rfd::FileDialog::new()
                        .add_filter("glTF scenes and manifests", &["gltf", "glb", "toml"])
                        .pick_file()
                    {
                        let _ = tx.send(p);
                        wake();
                    }
                });
            }
            if ui
                .add_enabled(self.scene.is_some(), egui::Button::new("Reload"))
                .clicked()
            {
                self.reload();
            }
            if let Some((_, s, _)) = &self.loading {
                ui.spinner();
                ui.label(format!("Loading {}…", s.label()));
            }
        });
        if let Some(s) = &self.scene {
            ui.label(format!(
                "Triangles: {} · {} (geometry + BVH)",
                thousands(s.triangles as u64),
                bytes(s.bytes.total()),
            ));
            ui.label(format!(
                "load {:.2} s, BVH {:.2} s",
                s.load_seconds, s.build_seconds
            ));
        }
    }

    fn camera_controls(&mut self, ui: &mut egui::Ui) {
        let Some(scene) = &self.scene else { return };
        let mut pick = None;
        egui::ComboBox::from_label("Camera")
            .selected_text("choose…")
            .show_ui(ui, |ui| {
                for (i, c) in scene.cameras.iter().enumerate() {
                    if ui
                        .selectable_label(false, format!("scene camera {i}"))
                        .clicked()
                    {
                        pick = Some(*c);
                    }
                }
                if ui.selectable_label(false, "framing the scene").clicked() {
                    pick = Some(Camera::framing(&scene.bounds));
                }
            });
        if let Some(c) = pick {
            self.camera = ViewCamera::from_camera(&c);
            self.camera_moved();
        }
        ui.label("Left drag: orbit · middle/shift drag: pan · wheel: dolly · right drag + WASD/QE: fly · F: frame");
    }

    fn settings_controls(&mut self, ui: &mut egui::Ui) {
        let label = |(w, h): (u32, u32)| format!("{w} × {h}");
        let named = NAMED_RESOLUTIONS.contains(&self.resolution);
        egui::ComboBox::from_label("Resolution")
            .selected_text(if named {
                label(self.resolution)
            } else {
                "custom".into()
            })
            .show_ui(ui, |ui| {
                for r in NAMED_RESOLUTIONS {
                    ui.selectable_value(&mut self.resolution, r, label(r));
                }
                if ui.selectable_label(!named, "custom").clicked() && named {
                    self.resolution = (800, 600);
                }
            });
        if !named {
            ui.horizontal(|ui| {
                ui.add(
                    egui::DragValue::new(&mut self.resolution.0)
                        .range(1..=crate::settings::MAX_DIMENSION),
                );
                ui.label("×");
                ui.add(
                    egui::DragValue::new(&mut self.resolution.1)
                        .range(1..=crate::settings::MAX_DIMENSION),
                );
            });
        }
        ui.horizontal(|ui| {
            ui.label("Engine");
            ui.radio_value(&mut self.engine, EngineChoice::Cpu, "CPU");
            let why = match &self.devices {
                None => Some("looking for Vulkan devices…".to_string()),
                Some(Err(e)) => Some(e.clone()),
                Some(Ok(_)) => None,
            };
            let r = ui.add_enabled(
                why.is_none(),
                egui::RadioButton::new(self.engine == EngineChoice::Vulkan, "Vulkan"),
            );
            if r.clicked() {
                self.engine = EngineChoice::Vulkan;
            }
            if let Some(w) = why {
                r.on_disabled_hover_text(w);
            }
        });
        if let Some(Ok(devices)) = &self.devices {
            let mut device = self.device;
            egui::ComboBox::from_label("Device")
                .selected_text(devices.get(device).cloned().unwrap_or_default())
                .show_ui(ui, |ui| {
                    for (i, d) in devices.iter().enumerate() {
                        ui.selectable_value(&mut device, i, d);
                    }
                });
            if device != self.device {
                self.device = device;
                self.switch_device(device);
            }
        }
        ui.horizontal(|ui| {
            ui.label("Acceleration");
            ui.radio_value(&mut self.accel, Accel::Bvh, "BVH");
            ui.radio_value(&mut self.accel, Accel::Array, "Array");
        });
        ui.add_enabled_ui(self.engine == EngineChoice::Cpu, |ui| {
            ui.horizontal(|ui| {
                ui.checkbox(&mut self.multithreaded, "Multithreaded");
                ui.add_enabled(
                    self.multithreaded,
                    egui::DragValue::new(&mut self.threads)
                        .range(1..=256)
                        .suffix(" threads"),
                );
            });
        });
        egui::ComboBox::from_label("Samples per pixel")
            .selected_text(self.spp.to_string())
            .show_ui(ui, |ui| {
                for s in SPP_CHOICES {
                    ui.selectable_value(&mut self.spp, s, s.to_string());
                }
            });
        ui.horizontal(|ui| {
            ui.label("Background");
            ui.color_edit_button_rgb(&mut self.background);
        });
        ui.add(
            egui::Slider::new(&mut self.display.exposure, -8.0..=8.0)
                .step_by(0.25)
                .text("Exposure (EV)"),
        );
        egui::ComboBox::from_label("Tone curve")
            .selected_text(tonemap_label(self.display.tonemap))
            .show_ui(ui, |ui| {
                for t in [ToneMap::Clamp, ToneMap::Reinhard, ToneMap::AcesFitted] {
                    ui.selectable_value(&mut self.display.tonemap, t, tonemap_label(t));
                }
            });
    }

    /// Re-encodes the preview and result textures after an exposure or tone-curve change.
    fn refresh_display(&mut self) {
        if self.display == self.shown_display {
            return;
        }
        self.shown_display = self.display;
        if let (Some(t), Some(i)) = (&mut self.preview_texture, &self.preview_image) {
            t.set(color_image(i, &self.display), TextureOptions::NEAREST);
        }
        if let Some(r) = &mut self.result {
            r.texture.set(
                color_image(&r.image, &self.display),
                TextureOptions::NEAREST,
            );
            r.recipe.display = self.display;
        }
    }

    /// Restarts the render thread on another Vulkan device and sends it the scene again.
    fn switch_device(&mut self, index: usize) {
        self.options.gpu.device = Some(DeviceSelector::Index(index));
        let (reply_tx, replies) = channel();
        self.render =
            RenderThread::start(self.options.gpu.clone(), reply_tx, waker(&self.ctx_slot));
        self.replies = replies;
        self.running = None;
        self.preview_inflight = None;
        self.preview_have = None;
        self.reload();
    }

    fn render_controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let can = self.scene.is_some() && self.running.is_none();
            if ui.add_enabled(can, egui::Button::new("Render")).clicked() {
                self.start_render();
            }
            if self.running.is_some() && ui.button("Cancel").clicked() {
                self.cancel_render();
            }
        });
        if let Some(r) = &self.running {
            let total = r.job.settings.pixel_count().max(1) as f32;
            let done = r.job.progress.load(Ordering::Relaxed) as f32;
            ui.add(
                egui::ProgressBar::new(done / total)
                    .show_percentage()
                    .text(format!("{:.1} s", r.started.elapsed().as_secs_f64())),
            );
        }
        if self.result.is_some() {
            ui.horizontal(|ui| {
                ui.label("Save as");
                ui.text_edit_singleline(&mut self.save_path);
            });
            ui.horizontal(|ui| {
                if ui.button("Save").clicked() {
                    let p = PathBuf::from(&self.save_path);
                    self.save_result(p);
                }
                if ui.button("Copy as command").clicked() {
                    if let Some(c) = self.command_for_result() {
                        ui.ctx().copy_text(c.clone());
                        self.status = "command copied".into();
                        self.command = Some(c);
                    }
                }
            });
            if let Some(c) = &self.command {
                let mut c = c.clone();
                ui.add(
                    egui::TextEdit::multiline(&mut c)
                        .desired_rows(2)
                        .interactive(true),
                );
            }
        }
    }

    fn preview(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label(format!(
                "Preview: {} frames/s · {:.2} Mrays/s",
                self.preview_fps(),
                self.preview_mrays
            ));
        });
        let avail = ui.available_size();
        let (w, h) = self.resolution;
        let aspect = w as f32 / h as f32;
        let size = if avail.x / avail.y.max(1.0) > aspect {
            Vec2::new(avail.y * aspect, avail.y)
        } else {
            Vec2::new(avail.x, avail.x / aspect)
        };
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        if let Some(t) = &self.preview_texture {
            ui.painter().image(
                t.id(),
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                Color32::WHITE,
            );
        }
        self.navigate(ui, &response, rect);
    }

    /// Camera navigation over the preview (see `navigation.rs` for each move).
    fn navigate(&mut self, ui: &egui::Ui, response: &egui::Response, rect: egui::Rect) {
        let before = self.camera;
        let (delta, shift, scroll, keys, dt, fly_button) = ui.input(|i| {
            let k = |key| if i.key_down(key) { 1.0 } else { 0.0 };
            (
                i.pointer.delta(),
                i.modifiers.shift,
                i.smooth_scroll_delta.y,
                Vec3::new(
                    k(Key::D) - k(Key::A),
                    k(Key::E) - k(Key::Q),
                    k(Key::W) - k(Key::S),
                ),
                i.stable_dt.min(0.1),
                i.pointer.button_down(PointerButton::Secondary),
            )
        });
        if response.dragged_by(PointerButton::Primary) && !shift {
            self.camera.orbit(delta.x, delta.y);
        } else if response.dragged_by(PointerButton::Middle)
            || (response.dragged_by(PointerButton::Primary) && shift)
        {
            self.camera.pan(delta.x, delta.y, rect.height());
        } else if response.dragged_by(PointerButton::Secondary) {
            self.camera.look(delta.x, delta.y);
        }
        if response.hovered() && scroll != 0.0 {
            self.camera.dolly(scroll);
        }
        if let Some(s) = &self.scene {
            if fly_button && keys != Vec3::ZERO && (response.hovered() || response.dragged()) {
                self.camera.fly(keys, dt, s.bounds.diagonal().length());
            }
            if response.hovered() && ui.input(|i| i.key_pressed(Key::F)) {
                let b = s.bounds;
                self.camera.frame(&b);
            }
        }
        if self.camera != before {
            self.camera_moved();
        }
    }

    fn result_window(&mut self, ctx: &egui::Context) {
        let Some(r) = &mut self.result else { return };
        let mut clicked = None;
        // Over the preview, clear of the controls.
        egui::Window::new("Result")
            .default_pos([330.0, 40.0])
            .default_size([660.0, 480.0])
            .resizable(true)
            .show(ctx, |ui| {
                let s = &r.recipe.settings;
                let rays = s.pixel_count() * s.spp as u64;
                let threads = match r.recipe.engine {
                    EngineChoice::Cpu => format!("{} thread(s)", s.threads),
                    EngineChoice::Vulkan => "Vulkan".into(),
                };
                ui.label(format!(
                    "{} × {} · {:.3} s · {:.2} Mrays/s · {} · {} · {} · {} spp",
                    s.width,
                    s.height,
                    r.seconds,
                    rays as f64 / r.seconds.max(1e-9) / 1e6,
                    r.engine_label,
                    s.accel.name(),
                    threads,
                    s.spp
                ));
                ui.horizontal(|ui| {
                    ui.radio_value(&mut r.zoom, 0.0, "Fit");
                    ui.radio_value(&mut r.zoom, 1.0, "1:1");
                    ui.radio_value(&mut r.zoom, 2.0, "2×");
                    ui.radio_value(&mut r.zoom, 4.0, "4×");
                });
                let img = Vec2::new(r.image.width as f32, r.image.height as f32);
                let mut show = |ui: &mut egui::Ui, size: Vec2| {
                    let (rect, resp) = ui.allocate_exact_size(size, Sense::click());
                    ui.painter().image(
                        r.texture.id(),
                        rect,
                        egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                        Color32::WHITE,
                    );
                    if let Some((x, y)) = r.marked {
                        let c = rect.min
                            + Vec2::new((x as f32 + 0.5) / img.x, (y as f32 + 0.5) / img.y)
                                * rect.size();
                        ui.painter().circle_stroke(c, 6.0, (2.0, Color32::YELLOW));
                    }
                    if let Some(p) = resp.interact_pointer_pos().filter(|_| resp.clicked()) {
                        let uv = (p - rect.min) / rect.size();
                        let x = ((uv.x * img.x) as u32).min(r.image.width - 1);
                        let y = ((uv.y * img.y) as u32).min(r.image.height - 1);
                        clicked = Some((x, y));
                    }
                    rect
                };
                let drawn = if r.zoom == 0.0 {
                    let avail = ui.available_size().max(Vec2::splat(16.0));
                    let scale = (avail.x / img.x).min(avail.y / img.y);
                    show(ui, img * scale)
                } else {
                    let zoom = r.zoom;
                    egui::ScrollArea::both()
                        .show(ui, |ui| show(ui, img * zoom))
                        .inner
                };
                r.drawn = Some(drawn);
                ui.label("Click a pixel to trace it.");
            });
        if let Some((x, y)) = clicked {
            self.trace_pixel(x, y);
        }
        if let Some(t) = &self.trace {
            let mut open = true;
            egui::Window::new("Pixel trace")
                .open(&mut open)
                .default_pos([700.0, 420.0])
                .show(ctx, |ui| {
                    ui.add(egui::Label::new(egui::RichText::new(t).monospace()));
                });
            if !open {
                self.trace = None;
            }
        }
    }
}

/// A closure that asks the UI for a repaint, once the UI's context is known.
fn waker(slot: &Arc<Mutex<Option<egui::Context>>>) -> Arc<dyn Fn() + Send + Sync> {
    let slot = Arc::clone(slot);
    Arc::new(move || {
        if let Some(c) = slot.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            c.request_repaint();
        }
    })
}

/// The image as the PNG would show it (8-bit sRGB after `display`).
fn color_image(image: &RadianceImage, display: &Display) -> egui::ColorImage {
    egui::ColorImage::from_rgb(
        [image.width as usize, image.height as usize],
        &image.to_srgb8_with(display),
    )
}

fn tonemap_label(t: ToneMap) -> &'static str {
    match t {
        ToneMap::Clamp => "clamp",
        ToneMap::Reinhard => "Reinhard",
        ToneMap::AcesFitted => "ACES (fitted)",
    }
}

fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn bytes(b: u64) -> String {
    if b < 1_000_000 {
        format!("{:.1} kB", b as f64 / 1e3)
    } else {
        format!("{:.1} MB", b as f64 / 1e6)
    }
}
