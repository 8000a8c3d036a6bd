//! eyerays — a reference ray caster for glTF 2.0 scenes.
//!
//! One eye ray through the centre of each pixel, the closest triangle it hits, and Lambertian
//! direct light from point and spot lights. Two engines compute the same image: the CPU engine
//! ([`cpu::RayTracer`]) and the Vulkan compute engine ([`gpu`]).
//!
//! ```no_run
//! use eyerays::{cpu::RayTracer, scene::Scene, settings::{Accel, RenderSettings}};
//! let scene = Scene::cornell_box();
//! let mut rt = RayTracer::new();
//! rt.set_scene(&scene);
//! let settings = RenderSettings::new(320, 200, 2, Accel::Bvh);
//! let image = rt.render(&settings, &scene.camera(None).unwrap(), None).unwrap();
//! image.save(std::path::Path::new("cornell.png")).unwrap();
//! ```

pub mod accel;
pub mod camera;
pub mod cpu;
pub mod error;
pub mod geometry;
pub mod gpu;
pub mod hardcases;
pub mod image;
pub mod layout;
pub mod lights;
pub mod metrics;
pub mod octahedral;
pub mod packed;
pub mod reference;
pub mod scene;
pub mod settings;
pub mod shading;
pub mod texture;
pub mod tiles;
#[cfg(feature = "viewer")]
pub mod viewer;

pub use error::{Error, Result};
