//! The interactive viewer (`eyerays view`, the `viewer` feature): a live preview ray cast by
//! the engines themselves while the camera moves, the scene list, the course's settings, a
//! Render button with progress and Cancel, the last result with its time, a pixel trace, Save
//! and "Copy as command".
//!
//! The viewer renders nothing itself: every pixel comes from [`crate::cpu::RayTracer`] or
//! [`crate::gpu::GpuEngine`] on the render thread (`worker.rs`), so a preview, a result and
//! `eyerays render` with the copied command give the same image.
//!
//! | file | job |
//! |---|---|
//! | `app.rs` | the window: controls, preview, result, trace |
//! | `worker.rs` | loading threads and the render thread with its newest-job slots |
//! | `navigation.rs` | orbit, pan, dolly, fly, frame |
//! | `catalog.rs` | the scene list |
//! | `command.rs` | the `eyerays render` line of a result |

mod app;
pub mod catalog;
pub mod command;
pub mod navigation;
pub mod worker;

use std::path::PathBuf;

pub use app::{RenderResult, ViewerApp};
pub use worker::EngineChoice;

use eframe::egui;

use crate::gpu::GpuOptions;
use crate::scene::LoadOptions;

/// How the viewer starts.
#[derive(Clone, Debug)]
pub struct ViewerOptions {
    /// The first scene (`None`: the built-in Cornell box).
    pub scene: Option<PathBuf>,
    /// Directories whose scene files the scene list offers.
    pub scene_dirs: Vec<PathBuf>,
    pub load: LoadOptions,
    pub gpu: GpuOptions,
    /// Worker threads of the CPU engine when multithreaded.
    pub threads: usize,
    pub engine: EngineChoice,
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        ViewerApp::ui(self, ui);
    }
}

/// Opens the viewer window and runs until it is closed.
pub fn run(options: ViewerOptions) -> Result<(), String> {
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("eyerays")
            .with_inner_size([1180.0, 760.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
    eframe::run_native(
        "eyerays",
        native,
        Box::new(move |_cc| Ok(Box::new(ViewerApp::new(options)))),
    )
    .map_err(|e| format!("cannot open the viewer window: {e}"))
}
