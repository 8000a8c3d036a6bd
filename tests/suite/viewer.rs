//! The viewer, driven headless through egui_kittest: widgets are found by their labels (through
//! AccessKit) and clicked; the images it shows are compared with the library's renders and
//! with `eyerays render` run on the copied command.
#![cfg(feature = "viewer")]

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use eframe::egui;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use eyerays::cpu::RayTracer;
use eyerays::scene::Scene;
use eyerays::settings::Accel;
use eyerays::viewer::navigation::{ViewCamera, DOLLY_PER_POINT, ORBIT_RADIANS_PER_POINT};
use eyerays::viewer::{EngineChoice, ViewerApp, ViewerOptions};
use glam::Vec3;

use crate::common::{
    eyerays_ok, gpu_options, load_options, repo, shared_scenes, triangle_gltf, TempDir,
};

fn options(scene: Option<PathBuf>) -> ViewerOptions {
    ViewerOptions {
        scene,
        scene_dirs: vec![repo().join("scenes")],
        load: load_options(),
        gpu: gpu_options(),
        threads: 2,
        engine: EngineChoice::Cpu,
    }
}

fn harness(options: ViewerOptions) -> Harness<'static, ViewerApp> {
    let mut h = Harness::builder()
        .with_size(egui::Vec2::new(1280.0, 860.0))
        .build_ui_state(
            |ui, app: &mut ViewerApp| app.ui(ui),
            ViewerApp::new(options),
        );
    wait(&mut h, "the first scene", |a| {
        a.scene.is_some() && !a.is_loading()
    });
    h
}

/// Runs frames until `done` holds (the work happens on the viewer's threads).
fn wait(h: &mut Harness<'static, ViewerApp>, what: &str, done: impl Fn(&ViewerApp) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what} (error: {:?})",
            h.state().error
        );
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    h.step();
}

/// Clicks a combo box, then the entry labelled `entry`.
fn choose(h: &mut Harness<'static, ViewerApp>, combo: &str, entry: &str) {
    h.get_by_label(combo).click();
    h.step();
    h.step();
    h.get_by_label(entry).click();
    h.step();
    h.step();
}

fn render(h: &mut Harness<'static, ViewerApp>) {
    // The Render button waits for the scene: under a loaded machine the load may still run.
    wait(h, "the scene to load", |a| {
        !a.is_loading() && a.scene.is_some()
    });
    let before = h.state().result.as_ref().map(|r| r.seconds);
    // A click goes where the button was last drawn; under load a click was seen to miss it (an
    // asynchronous preview frame or load changing the layout between frames), so click until a
    // render has started or finished: a button that never starts one still fails here.
    let started =
        |a: &ViewerApp| a.is_rendering() || a.result.as_ref().map(|r| r.seconds) != before;
    let start = Instant::now();
    while !started(h.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the Render button never started a render"
        );
        h.get_by_label("Render").click();
        h.step();
    }
    wait(h, "the render", |a| {
        !a.is_rendering() && a.result.as_ref().map(|r| r.seconds) != before
    });
    assert!(h.state().error.is_none(), "{:?}", h.state().error);
}

fn result_pixels(h: &Harness<'static, ViewerApp>) -> Vec<Vec3> {
    h.state()
        .result
        .as_ref()
        .expect("a result")
        .image
        .pixels
        .clone()
}

#[test]
fn starts_on_the_cornell_box_with_its_triangle_count() {
    let h = harness(options(None));
    let n = Scene::cornell_box().triangles.len();
    h.get_by_label_contains(&format!("Triangles: {n} ·"));
    h.get_by_label("Render");
    h.get_by_label_contains("Preview:");
}

#[test]
fn render_button_gives_the_library_image_and_toggles_keep_it() {
    let mut h = harness(options(None));
    choose(&mut h, "Resolution", "320 × 200");
    render(&mut h);
    let r = h.state().result.as_ref().unwrap();
    assert_eq!((r.image.width, r.image.height), (320, 200));
    h.get_by_label_contains("320 × 200 ·");
    h.get_by_label_contains(" s · ");
    let camera = h.state().camera.camera();
    let settings = h.state().settings();
    assert_eq!(settings.threads, 2);

    let scene = Scene::cornell_box();
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let expected = rt.render(&settings, &camera, None).unwrap();
    let bvh_mt = result_pixels(&h);
    assert_eq!(
        bvh_mt, expected.pixels,
        "the viewer's image is the library's"
    );

    h.get_by_label("Array").click();
    h.step();
    render(&mut h);
    assert_eq!(
        h.state().result.as_ref().unwrap().recipe.settings.accel,
        Accel::Array
    );
    assert_eq!(result_pixels(&h), bvh_mt, "array = BVH");

    h.get_by_label("Multithreaded").click();
    h.step();
    render(&mut h);
    assert_eq!(
        h.state().result.as_ref().unwrap().recipe.settings.threads,
        1
    );
    assert_eq!(result_pixels(&h), bvh_mt, "1 thread = 2 threads");
}

#[test]
fn another_scene_changes_the_triangle_count_and_a_broken_one_keeps_the_last() {
    let t = TempDir::new("viewer-scenes");
    let broken = t.path("broken.gltf");
    std::fs::write(&broken, "{ \"asset\": ").unwrap();
    let mut o = options(None);
    o.scene_dirs.push(t.dir().to_path_buf());
    let mut h = harness(o);
    let cornell = Scene::cornell_box().triangles.len();
    choose(&mut h, "Scene", "texture-showcase.gltf");
    wait(&mut h, "the showcase", |a| !a.is_loading());
    let showcase = Scene::load(&repo().join("scenes/texture-showcase.gltf"))
        .unwrap()
        .triangles
        .len();
    assert_ne!(showcase, cornell);
    h.get_by_label_contains(&format!("Triangles: {showcase} ·"));

    choose(&mut h, "Scene", "broken.gltf");
    wait(&mut h, "the broken scene", |a| !a.is_loading());
    let err = h.state().error.clone().expect("an error");
    assert!(err.contains("broken.gltf"), "{err}");
    h.get_by_label_contains("Error: ");
    h.get_by_label_contains(&format!("Triangles: {showcase} ·"));
    assert!(h.state().scene.as_ref().unwrap().source.label() == "texture-showcase.gltf");
}

#[test]
fn a_file_dropped_on_the_window_becomes_the_scene() {
    let t = TempDir::new("viewer-drop");
    let dropped = t.path("dropped.gltf");
    std::fs::write(&dropped, serde_json::to_vec(&triangle_gltf()).unwrap()).unwrap();
    /// A file as the windowing integration hands it over.
    #[derive(Debug)]
    struct Dropped(PathBuf);
    impl egui::DroppedFile for Dropped {
        fn path(&self) -> &std::path::Path {
            &self.0
        }
        fn bytes(&self) -> Result<Vec<u8>, String> {
            std::fs::read(&self.0).map_err(|e| e.to_string())
        }
    }
    let mut h = harness(options(None));
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(dropped)));
    h.step();
    wait(&mut h, "the dropped scene", |a| {
        !a.is_loading() && a.scene.as_ref().unwrap().source.label() == "dropped.gltf"
    });
    h.get_by_label_contains("Triangles: 1 ·");
}

#[test]
fn reload_reads_an_edited_manifest_and_keeps_the_camera() {
    let t = TempDir::new("viewer-reload");
    let one = triangle_gltf();
    std::fs::write(t.path("one.gltf"), serde_json::to_vec(&one).unwrap()).unwrap();
    let two = crate::common::gltf_json(
        &crate::common::QUAD,
        Some(&crate::common::QUAD_INDICES),
        serde_json::json!([{"mesh": 0}]),
        &[0],
        serde_json::json!({}),
    );
    std::fs::write(t.path("two.gltf"), two).unwrap();
    let manifest = t.path("scene.toml");
    std::fs::write(&manifest, "model = \"one.gltf\"\n").unwrap();
    let mut h = harness(options(Some(manifest.clone())));
    h.get_by_label_contains("Triangles: 1 ·");
    h.state_mut().camera.orbit(40.0, 0.0);
    let camera = h.state().camera;
    std::fs::write(&manifest, "model = \"two.gltf\"\n").unwrap();
    h.get_by_label("Reload").click();
    h.step();
    wait(&mut h, "the reload", |a| !a.is_loading());
    h.get_by_label_contains("Triangles: 2 ·");
    assert_eq!(h.state().camera, camera, "Reload keeps the camera");
}

#[test]
fn clicking_a_pixel_traces_it_as_the_cli_does() {
    let mut h = harness(options(None));
    choose(&mut h, "Resolution", "256 × 128");
    render(&mut h);
    let rect = h.state().result.as_ref().unwrap().drawn.expect("drawn");
    // The centre of pixel (100, 70) on screen.
    let at = rect.min + egui::vec2(100.5 / 256.0, 70.5 / 128.0) * rect.size();
    for e in [
        egui::Event::PointerMoved(at),
        egui::Event::PointerButton {
            pos: at,
            button: egui::PointerButton::Primary,
            pressed: true,
            modifiers: Default::default(),
        },
        egui::Event::PointerButton {
            pos: at,
            button: egui::PointerButton::Primary,
            pressed: false,
            modifiers: Default::default(),
        },
    ] {
        h.event(e);
        h.step();
    }
    wait(&mut h, "the trace", |a| a.trace.is_some());
    assert_eq!(h.state().result.as_ref().unwrap().marked, Some((100, 70)));
    let trace = h.state().trace.clone().unwrap();
    h.get_by_label(&trace);
    let args = h
        .state()
        .result
        .as_ref()
        .unwrap()
        .recipe
        .args(&PathBuf::from("unused.png"));
    let mut args = args[..args.len() - 2].to_vec();
    args.extend(["--pixel".into(), "100,70".into()]);
    let out = eyerays_ok(&args);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), trace);
}

#[test]
fn cancel_stops_a_long_array_render_quickly() {
    let crytek = repo().join("scenes/crytek-sponza.toml");
    let _ = shared_scenes();
    let mut h = harness(options(Some(crytek)));
    choose(&mut h, "Resolution", "1280 × 720");
    h.get_by_label("Array").click();
    h.step();
    h.get_by_label("Render").click();
    h.step();
    assert!(h.state().is_rendering());
    std::thread::sleep(Duration::from_millis(300));
    h.step();
    h.get_by_label("Cancel").click();
    let cancelled = Instant::now();
    h.step();
    wait(&mut h, "the cancelled render to stop", |a| {
        !a.is_rendering()
    });
    let took = cancelled.elapsed();
    assert!(took < Duration::from_millis(500), "Cancel took {took:?}");
    assert!(h.state().result.is_none());
    assert_eq!(h.state().status, "render cancelled");
}

#[test]
fn copy_as_command_reproduces_the_saved_png() {
    let t = TempDir::new("viewer-command");
    // Loaded with a filter of its own (the showcase's image differs by filter at this size).
    let mut o = options(Some(repo().join("scenes/texture-showcase.gltf")));
    o.load.texture_filter = eyerays::texture::TextureFilter::Bilinear;
    let mut h = harness(o);
    choose(&mut h, "Resolution", "320 × 200");
    // A camera of its own, so the command has to carry it.
    h.state_mut().camera.orbit(25.0, -10.0);
    h.state_mut().camera.dolly(30.0);
    // And a display of its own: the command carries --exposure and --tonemap.
    h.state_mut().display = eyerays::image::Display {
        exposure: 1.25,
        tonemap: eyerays::image::ToneMap::Reinhard,
    };
    render(&mut h);
    let saved = t.path("viewer.png");
    h.state_mut().save_path = saved.display().to_string();
    h.get_by_label("Save").click();
    h.step();
    wait(&mut h, "the save", |a| a.status.starts_with("saved"));
    h.get_by_label("Copy as command").click();
    h.step();
    let command = h.state().command.clone().expect("a command");
    assert!(command.starts_with("eyerays render "), "{command}");
    assert!(
        command.contains("--filter bilinear")
            && command.contains("--exposure 1.25 --tonemap reinhard"),
        "{command}"
    );
    let mut words = shlex::split(&command).unwrap();
    let n = words.len();
    words[n - 1] = t.path("cli.png").display().to_string();
    eyerays_ok(&words[1..]);
    assert_eq!(
        std::fs::read(t.path("cli.png")).unwrap(),
        std::fs::read(&saved).unwrap(),
        "{command}"
    );
}

#[test]
fn vulkan_engine_renders_the_same_image_in_the_viewer() {
    let mut h = harness(options(None));
    wait(&mut h, "the device list", |a| a.devices.is_some());
    assert!(
        matches!(&h.state().devices, Some(Ok(d)) if !d.is_empty()),
        "{:?}",
        h.state().devices
    );
    choose(&mut h, "Resolution", "256 × 128");
    render(&mut h);
    let cpu = result_pixels(&h);
    h.get_by_label("Vulkan").click();
    h.step();
    assert_eq!(h.state().engine, EngineChoice::Vulkan);
    render(&mut h);
    let gpu = result_pixels(&h);
    let worst = cpu
        .iter()
        .zip(&gpu)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0f32, f32::max);
    assert!(worst < 1e-4, "largest CPU/Vulkan difference {worst}");
}

/// Drags over the preview with `button`, from its centre by `by` points, one move per frame.
fn drag(
    h: &mut Harness<'static, ViewerApp>,
    button: egui::PointerButton,
    by: egui::Vec2,
    modifiers: egui::Modifiers,
) {
    let at = egui::pos2(800.0, 420.0);
    h.event(egui::Event::ModifiersChanged(modifiers));
    h.event(egui::Event::PointerMoved(at));
    h.step();
    h.event(egui::Event::PointerButton {
        pos: at,
        button,
        pressed: true,
        modifiers,
    });
    h.step();
    for i in 1..=4 {
        h.event(egui::Event::PointerMoved(at + by * (i as f32 / 4.0)));
        h.step();
    }
    h.event(egui::Event::PointerButton {
        pos: at + by,
        button,
        pressed: false,
        modifiers,
    });
    h.step();
    h.event(egui::Event::ModifiersChanged(Default::default()));
    h.step();
}

#[test]
fn drags_wheel_and_fly_keys_move_the_camera_as_documented() {
    let mut h = harness(options(None));
    let c0 = h.state().camera;
    let d0 = c0.eye.distance(c0.target);

    // Left drag: orbit about the pivot by ORBIT_RADIANS_PER_POINT per point; the distance stays.
    drag(
        &mut h,
        egui::PointerButton::Primary,
        egui::vec2(40.0, 0.0),
        Default::default(),
    );
    let c1 = h.state().camera;
    assert_eq!(c1.target, c0.target);
    assert!((c1.eye.distance(c1.target) - d0).abs() < 1e-3 * d0);
    let turned = (c0.eye - c0.target).angle_between(c1.eye - c1.target);
    // egui starts a drag after a few points of travel, so some of the first move may be lost.
    assert!(
        turned > 30.0 * ORBIT_RADIANS_PER_POINT && turned <= 40.0 * ORBIT_RADIANS_PER_POINT + 1e-4,
        "turned {turned} rad"
    );
    // The eye moved to the left of the old view (the scene turns right, as if grabbed).
    let right = (c0.target - c0.eye).cross(c0.up).normalize();
    assert!((c1.eye - c0.eye).dot(right) < 0.0);

    // Shift + left drag: pan; eye and target move together.
    drag(
        &mut h,
        egui::PointerButton::Primary,
        egui::vec2(0.0, 30.0),
        egui::Modifiers::SHIFT,
    );
    let c2 = h.state().camera;
    assert!((c2.eye - c1.eye - (c2.target - c1.target)).length() < 1e-4);
    assert!(c2.target != c1.target);

    // Wheel: dolly by (1 − DOLLY_PER_POINT)^points.
    h.event(egui::Event::PointerMoved(egui::pos2(800.0, 420.0)));
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(0.0, 50.0),
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Unknown,
        modifiers: Default::default(),
    });
    for _ in 0..30 {
        h.step();
    }
    let c3 = h.state().camera;
    let ratio = c3.eye.distance(c3.target) / c2.eye.distance(c2.target);
    let expected = (1.0 - DOLLY_PER_POINT).powf(50.0);
    assert!(
        (ratio - expected).abs() < 0.02,
        "dolly ratio {ratio}, expected {expected}"
    );

    // Right button held + W: fly forward; the view direction stays.
    let at = egui::pos2(800.0, 420.0);
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Secondary,
        pressed: true,
        modifiers: Default::default(),
    });
    h.key_down(egui::Key::W);
    for _ in 0..10 {
        h.step();
    }
    h.key_up(egui::Key::W);
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Secondary,
        pressed: false,
        modifiers: Default::default(),
    });
    h.step();
    let c4 = h.state().camera;
    let forward = (c3.target - c3.eye).normalize();
    let moved = c4.eye - c3.eye;
    assert!(moved.dot(forward) > 0.0, "flew {moved:?}");
    assert!((moved - forward * moved.dot(forward)).length() < 1e-3 * moved.length().max(1e-6));
    assert!(((c4.target - c4.eye).normalize() - forward).length() < 1e-4);
}

#[test]
fn navigation_moves_follow_their_formulas() {
    let c = ViewCamera {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        vfov_degrees: 45.0,
        ortho_half_height: None,
    };
    // A quarter turn: 157.08 points of drag to the right.
    let mut o = c;
    o.orbit(std::f32::consts::FRAC_PI_2 / ORBIT_RADIANS_PER_POINT, 0.0);
    assert!(
        (o.eye - Vec3::new(-5.0, 0.0, 0.0)).length() < 1e-3,
        "{:?}",
        o.eye
    );
    // Tilting stops short of the pole.
    let mut p = c;
    p.orbit(0.0, 1e4);
    assert!(p.eye.y < 5.0 && p.eye.y > 4.99 && (p.eye.length() - 5.0).abs() < 1e-3);
    assert!(p.camera().validate().is_ok());
    // Frame: the bounds' centre becomes the target, the sphere fits the field of view.
    let mut f = c;
    let mut b = eyerays::geometry::Bounds::EMPTY;
    b.grow(Vec3::new(9.0, 0.0, 0.0));
    b.grow(Vec3::new(11.0, 2.0, 2.0));
    f.frame(&b);
    assert_eq!(f.target, Vec3::new(10.0, 1.0, 1.0));
    let r = 3f32.sqrt();
    assert!((f.eye.distance(f.target) - r / (22.5f32.to_radians()).sin()).abs() < 1e-3);
    // The command-line camera is the viewer's camera.
    assert_eq!(f.camera().vfov, 45f32.to_radians());
}

/// The viewer in a real window: Xvfb, the glow backend on Mesa's OpenGL, a screenshot of the
/// screen. The preview area (found as the box of the render's black background) must match a
/// CPU render of the same camera after nearest-neighbour scaling: mean difference under 4 of
/// 255 per channel. Fails (never skips) without Xvfb and ImageMagick's `import`; CI installs
/// them. `EYERAYS_VIEWER_SCREENSHOT=path` keeps the screenshot (docs/images/viewer.png).
#[test]
fn real_window_shows_the_ray_cast_scene() {
    use std::io::BufRead;
    let (w, h) = (1180u32, 760u32);
    let mut xvfb = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            &format!("{w}x{h}x24"),
            "-nolisten",
            "tcp",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("Xvfb is needed for the real-window test (ci/install-deps.sh installs it)");
    let mut line = String::new();
    std::io::BufReader::new(xvfb.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let display = format!(":{}", line.trim());
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let _xvfb = Kill(xvfb);
    let _viewer = Kill(
        Command::new(env!("CARGO_BIN_EXE_eyerays"))
            .args(["view", "--threads", "2"])
            .env("DISPLAY", &display)
            .env_remove("WAYLAND_DISPLAY")
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    // The viewer's first view: the Cornell box's camera at the 640 × 400 preview.
    let scene = Scene::cornell_box();
    let mut rt = RayTracer::new();
    rt.set_scene(&scene);
    let settings = eyerays::settings::RenderSettings::new(640, 400, 2, Accel::Bvh);
    let camera = ViewCamera::from_camera(&scene.camera(None).unwrap()).camera();
    let expected = rt.render(&settings, &camera, None).unwrap().to_srgb8();

    let start = Instant::now();
    let mut last = String::from("no screenshot");
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(90),
            "the window never showed the scene: {last}"
        );
        std::thread::sleep(Duration::from_millis(500));
        let shot = Command::new("import")
            .args(["-window", "root", "png:-"])
            .env("DISPLAY", &display)
            .output()
            .expect("ImageMagick's import is needed for the real-window test");
        if !shot.status.success() {
            last = String::from_utf8_lossy(&shot.stderr).into_owned();
            continue;
        }
        let img = image::load_from_memory(&shot.stdout).unwrap().to_rgb8();
        // The preview is right of the controls; its corners are the black background, in runs
        // far longer than any black widget of the controls (the background swatch).
        let mut black: Vec<(u32, u32)> = Vec::new();
        for y in 0..img.height() {
            let mut run = 0;
            for x in 300..img.width() {
                run = if img.get_pixel(x, y).0 == [0, 0, 0] {
                    run + 1
                } else {
                    0
                };
                if run == 64 {
                    black.push((x - 63, y));
                }
                if run >= 64 {
                    black.push((x, y));
                }
            }
        }
        if black.is_empty() {
            last = "no preview yet".into();
            continue;
        }
        let x0 = black.iter().map(|p| p.0).min().unwrap();
        let x1 = black.iter().map(|p| p.0).max().unwrap() + 1;
        let y0 = black.iter().map(|p| p.1).min().unwrap();
        let y1 = black.iter().map(|p| p.1).max().unwrap() + 1;
        let (rw, rh) = (x1 - x0, y1 - y0);
        if rw < 320 || (rw as f32 / rh as f32 - 1.6).abs() > 0.02 {
            last = format!("preview box {rw}×{rh} at ({x0}, {y0}) is not the 640 × 400 preview");
            continue;
        }
        let mut sum = 0u64;
        for y in y0..y1 {
            for x in x0..x1 {
                let sx = ((x - x0) as f32 + 0.5) * 640.0 / rw as f32;
                let sy = ((y - y0) as f32 + 0.5) * 400.0 / rh as f32;
                let i = ((sy as usize).min(399) * 640 + (sx as usize).min(639)) * 3;
                let p = img.get_pixel(x, y).0;
                for c in 0..3 {
                    sum += (p[c] as i32 - expected[i + c] as i32).unsigned_abs() as u64;
                }
            }
        }
        let mean = sum as f64 / (rw * rh * 3) as f64;
        last = format!("preview box {rw}×{rh}: mean difference {mean:.2} of 255");
        if mean < 4.0 {
            if let Some(p) = std::env::var_os("EYERAYS_VIEWER_SCREENSHOT") {
                img.save(&p).unwrap();
            }
            break;
        }
    }
}
