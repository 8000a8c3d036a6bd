//! Scene manifests: a TOML file naming a glTF model plus the camera, lights and background
//! to render it with (the course scenes are model + light + camera).
//!
//! ```toml
//! model = "sponza-dabrovic/sponza.gltf"  # relative to this file, else searched in EYERAYS_SCENE_PATH
//!                                        # (unset: ../../shared/scenes from this file)
//! background = [0.0, 0.0, 0.0]           # radiance of a miss (optional)
//!
//! [camera]                               # optional; becomes camera 0
//! eye = [15.0, 5.0, -0.8]
//! target = [-20.0, 7.0, -0.8]
//! up = [0.0, 1.0, 0.0]
//! vfov = 60.0                            # vertical field of view, degrees
//!
//! [[lights]]                             # optional; when present they replace the model's lights
//! position = [15.0, 30.0, -5.5]
//! power = [10000.0, 10000.0, 10000.0]    # watts per channel
//! spot_target = [-7.0, 0.0, 0.0]         # optional: a spot light aimed at this point …
//! spot_half_angle = 0.6                  # … full power inside this half-angle (radians), zero outside
//!
//! [[lights]]                             # or a directional light:
//! direction = [0.0, -1.0, 0.2]           # the direction it travels (any length but 0)
//! irradiance = [2.0, 2.0, 2.0]           # W/m² per channel
//! ```
//!
//! The README's manifest table lists every key with its default and unit.

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

use super::{Light, LightKind, LoadOptions, Scene};
use crate::camera::Camera;
use crate::error::{Error, Result};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    model: String,
    #[serde(default)]
    background: Option<[f32; 3]>,
    #[serde(default)]
    camera: Option<ManifestCamera>,
    #[serde(default)]
    lights: Vec<ManifestLight>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestCamera {
    eye: [f32; 3],
    target: [f32; 3],
    up: [f32; 3],
    vfov: f32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestLight {
    #[serde(default)]
    position: Option<[f32; 3]>,
    #[serde(default)]
    power: Option<[f32; 3]>,
    /// A directional light: the direction it travels, and its irradiance (W/m²).
    #[serde(default)]
    direction: Option<[f32; 3]>,
    #[serde(default)]
    irradiance: Option<[f32; 3]>,
    #[serde(default)]
    spot_target: Option<[f32; 3]>,
    #[serde(default)]
    spot_half_angle: Option<f32>,
}

/// Loads a manifest and the model it names.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let m: Manifest = toml::from_str(&text).map_err(|e| {
        let element = match e.span() {
            Some(span) => {
                let line = text[..span.start].matches('\n').count() + 1;
                format!("line {line}")
            }
            None => "manifest".into(),
        };
        Error::manifest(path, element, e.message().to_string())
    })?;
    let model = resolve_model(path, &m.model, options.scene_path.as_deref())?;
    let mut scene = Scene::load_with(&model, options)?;
    if let Some(bg) = m.background {
        let bg = Vec3::from(bg);
        if !bg.is_finite() {
            return Err(Error::manifest(path, "background", "is not finite"));
        }
        scene.background = bg;
    }
    if let Some(c) = m.camera {
        let cam = Camera::new(c.eye.into(), c.target.into(), c.up.into(), c.vfov);
        cam.validate()
            .map_err(|msg| Error::manifest(path, "camera", msg))?;
        scene.cameras.insert(0, cam);
    }
    if !m.lights.is_empty() {
        scene.lights = m
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| light(path, i, l))
            .collect::<Result<_>>()?;
    }
    Ok(scene)
}

fn light(path: &Path, i: usize, l: &ManifestLight) -> Result<Light> {
    let element = format!("lights[{i}]");
    let (position, power) = match (l.position, l.power, l.direction, l.irradiance) {
        (None, None, Some(d), Some(e)) if l.spot_target.is_none() && l.spot_half_angle.is_none() => {
            return directional(path, element, d, e)
        }
        (Some(p), Some(w), None, None) => (Vec3::from(p), Vec3::from(w)),
        _ => {
            return Err(Error::manifest(
                path,
                element,
                "a light has position and power (point or spot), or direction and irradiance (directional)",
            ))
        }
    };
    if !position.is_finite() || !power.is_finite() {
        return Err(Error::manifest(
            path,
            element,
            "position and power must be finite",
        ));
    }
    if power.min_element() < 0.0 {
        return Err(Error::manifest(path, element, "power must not be negative"));
    }
    let kind = match (l.spot_target, l.spot_half_angle) {
        (None, None) => LightKind::Point,
        (Some(t), Some(half_angle)) => {
            let direction = (Vec3::from(t) - position).normalize_or_zero();
            if direction == Vec3::ZERO || !direction.is_finite() {
                return Err(Error::manifest(
                    path,
                    element,
                    "spot_target equals the light position",
                ));
            }
            if !(half_angle > 0.0 && half_angle <= std::f32::consts::PI) {
                return Err(Error::manifest(
                    path,
                    element,
                    "spot_half_angle must be in (0, π] radians",
                ));
            }
            LightKind::HardSpot {
                direction,
                half_angle,
            }
        }
        _ => {
            return Err(Error::manifest(
                path,
                element,
                "spot_target and spot_half_angle go together",
            ))
        }
    };
    Ok(Light {
        position,
        power,
        kind,
    })
}

fn directional(path: &Path, element: String, d: [f32; 3], e: [f32; 3]) -> Result<Light> {
    let (d, e) = (Vec3::from(d), Vec3::from(e));
    if !d.is_finite() || !e.is_finite() || d == Vec3::ZERO {
        return Err(Error::manifest(
            path,
            element,
            "direction must be finite and non-zero, irradiance finite",
        ));
    }
    if e.min_element() < 0.0 {
        return Err(Error::manifest(
            path,
            element,
            "irradiance must not be negative",
        ));
    }
    Ok(Light::directional(d, e))
}

/// The model path: relative to the manifest if it exists there, else the first hit in the
/// search path (`None`: `../../shared/scenes` from the manifest, where a checkout keeps them).
fn resolve_model(manifest: &Path, model: &str, search: Option<&[PathBuf]>) -> Result<PathBuf> {
    let model_path = Path::new(model);
    if model_path.is_absolute() {
        return Ok(model_path.to_path_buf());
    }
    let local = manifest.parent().unwrap_or(Path::new(".")).join(model_path);
    if local.exists() {
        return Ok(local);
    }
    let dirs: Vec<PathBuf> = match search {
        Some(dirs) => dirs.to_vec(),
        None => manifest
            .parent()
            .map(|d| vec![d.join("../../shared/scenes")])
            .unwrap_or_default(),
    };
    if let Some(p) = dirs.iter().map(|d| d.join(model_path)).find(|p| p.exists()) {
        return Ok(p);
    }
    Err(Error::manifest(
        manifest,
        "model",
        format!(
            "'{model}' is neither next to the manifest nor in the scene search path ({})",
            if search.is_none() {
                "unset, so only ../shared/scenes beside the repo was tried; e.g. export EYERAYS_SCENE_PATH=/path/to/scenes".to_string()
            } else {
                dirs.iter()
                    .map(|d| d.display().to_string())
                    .collect::<Vec<_>>()
                    .join(":")
            }
        ),
    ))
}
