//! "Copy as command": the `eyerays render` line that reproduces a result. Every number is
//! written with Rust's shortest round-trip formatting, so the command line parses back to the
//! very floats the viewer rendered with and the PNG is byte-identical.

use std::path::Path;

use glam::Vec3;

use super::navigation::ViewCamera;
use super::worker::EngineChoice;
use crate::image::{Display, ToneMap};
use crate::scene::LoadOptions;
use crate::settings::RenderSettings;
use crate::texture::TextureFilter;

/// Everything a result was rendered with.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderRecipe {
    /// The scene file (`None`: the built-in Cornell box).
    pub scene: Option<std::path::PathBuf>,
    pub camera: ViewCamera,
    pub settings: RenderSettings,
    pub engine: EngineChoice,
    /// The background, when it differs from the scene's own.
    pub background: Option<Vec3>,
    /// Exposure and tone curve of the 8-bit image.
    pub display: Display,
    /// How the scene was loaded (textures, placeholders, filter).
    pub load: LoadOptions,
}

fn vec3(v: Vec3) -> String {
    format!("{},{},{}", v.x, v.y, v.z)
}

impl RenderRecipe {
    /// The arguments after `eyerays` (the program name is not part of them), writing `output`.
    pub fn args(&self, output: &Path) -> Vec<String> {
        let mut a = vec!["render".to_string()];
        if let Some(p) = &self.scene {
            a.push(p.display().to_string());
        }
        let c = &self.camera;
        a.extend(["--eye".into(), vec3(c.eye)]);
        a.extend(["--target".into(), vec3(c.target)]);
        a.extend(["--up".into(), vec3(c.up)]);
        match c.ortho_half_height {
            Some(h) => a.extend(["--ortho".into(), h.to_string()]),
            None => a.extend(["--vfov".into(), c.vfov_degrees.to_string()]),
        }
        let s = &self.settings;
        a.extend(["--size".into(), format!("{}x{}", s.width, s.height)]);
        a.extend(["--accel".into(), s.accel.name().into()]);
        match self.engine {
            EngineChoice::Cpu => a.extend(["--threads".into(), s.threads.to_string()]),
            EngineChoice::Vulkan => a.extend(["--engine".into(), "vulkan".into()]),
        }
        if s.spp != 1 {
            a.extend(["--spp".into(), s.spp.to_string()]);
        }
        if self.load.no_textures {
            a.push("--no-textures".into());
        }
        if self.load.texture_placeholder {
            a.push("--texture-placeholder".into());
        }
        match self.load.texture_filter {
            TextureFilter::Trilinear => {}
            TextureFilter::Bilinear => a.extend(["--filter".into(), "bilinear".into()]),
            TextureFilter::Nearest => a.extend(["--filter".into(), "nearest".into()]),
        }
        if let Some(bg) = self.background {
            a.extend(["--background".into(), vec3(bg)]);
        }
        if self.display.exposure != 0.0 {
            a.extend(["--exposure".into(), self.display.exposure.to_string()]);
        }
        match self.display.tonemap {
            ToneMap::Clamp => {}
            ToneMap::Reinhard => a.extend(["--tonemap".into(), "reinhard".into()]),
            ToneMap::AcesFitted => a.extend(["--tonemap".into(), "aces".into()]),
        }
        a.extend(["-o".into(), output.display().to_string()]);
        a
    }

    /// The whole command line, quoted for a POSIX shell.
    pub fn command_line(&self, output: &Path) -> String {
        let args = self.args(output);
        let quoted: Vec<String> = args
            .iter()
            .map(|a| {
                shlex::try_quote(a)
                    .map(|q| q.into_owned())
                    .unwrap_or_else(|_| a.clone())
            })
            .collect();
        format!("eyerays {}", quoted.join(" "))
    }
}
