//! The integration tests: one binary (one link), a module per area.

mod bad_input;
mod common;
mod cpu_engine;
mod fuzz_loading;
mod gltf_variants;
mod gpu_engine;
mod layout;
mod lights_and_display;
mod loading;
mod octahedral;
mod pictures;
mod reference;
mod robustness;
mod texture_lod;
mod textures;
mod tiles;
mod viewer;
