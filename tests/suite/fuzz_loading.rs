//! A mutation fuzzer for the loading path (glTF JSON, GLB, data: URIs, images, manifests) that
//! runs on stable Rust: seeded mutations of real files, each loaded under `catch_unwind`. Every
//! input must give a scene or an error, never a panic. `EYERAYS_FUZZ_ITERS` sets the count
//! (default 3000); docs/robustness.md records a long run.

use crate::common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use eyerays::hardcases::Rng;
use eyerays::scene::{gltf_loader, manifest};

fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let d = common::shared_scenes();
    let r = common::repo();
    vec![
        (
            "cornell.gltf",
            std::fs::read(r.join("scenes/cornell-box.gltf")).unwrap(),
        ),
        (
            "showcase.gltf",
            std::fs::read(r.join("scenes/texture-showcase.gltf")).unwrap(),
        ),
        (
            "box.glb",
            std::fs::read(d.join("BoxTextured/glTF-Binary/BoxTextured.glb")).unwrap(),
        ),
        (
            "duck.glb",
            std::fs::read(d.join("Duck/glTF-Binary/Duck.glb")).unwrap(),
        ),
        (
            "meshopt.glb",
            std::fs::read(r.join("tests/data/cornell-meshopt.glb")).unwrap(),
        ),
        (
            "sparse.glb",
            std::fs::read(r.join("tests/data/fan-sparse.glb")).unwrap(),
        ),
        (
            "scene.toml",
            std::fs::read(r.join("scenes/damaged-helmet.toml")).unwrap(),
        ),
    ]
}

const INTERESTING: [&[u8]; 10] = [
    b"0",
    b"-1",
    b"4294967295",
    b"1e39",
    b"NaN",
    b"\"\"",
    b"null",
    b"[]",
    b"{}",
    b"99999999999",
];

fn mutate(src: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut v = src.to_vec();
    let n = 1 + (rng.next_f64() * 4.0) as usize;
    for _ in 0..n {
        if v.is_empty() {
            break;
        }
        let at = (rng.next_f64() * v.len() as f64) as usize % v.len();
        match (rng.next_f64() * 6.0) as u32 {
            0 => v[at] ^= 1 << ((rng.next_f64() * 8.0) as u32),
            1 => v[at] = (rng.next_f64() * 256.0) as u8,
            2 => v.truncate(at),
            3 => {
                let len = ((rng.next_f64() * 64.0) as usize).min(v.len() - at);
                let chunk = v[at..at + len].to_vec();
                v.splice(at..at, chunk);
            }
            4 => {
                // Replace a run of digits (a count, an index, an offset) by an extreme value.
                let start = (at..v.len()).find(|&i| v[i].is_ascii_digit()).unwrap_or(at);
                let end = (start..v.len())
                    .find(|&i| !v[i].is_ascii_digit())
                    .unwrap_or(v.len());
                let pick = INTERESTING
                    [(rng.next_f64() * INTERESTING.len() as f64) as usize % INTERESTING.len()];
                v.splice(start..end, pick.iter().copied());
            }
            _ => {
                let len = ((rng.next_f64() * 16.0) as usize).min(v.len() - at);
                v.drain(at..at + len);
            }
        }
    }
    v
}

#[test]
fn mutated_inputs_never_panic() {
    let iters: usize = std::env::var("EYERAYS_FUZZ_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let seeds = seeds();
    let tmp = common::TempDir::new("fuzz");
    let options = common::load_options();
    let mut rng = Rng::new(7);
    let (mut ok, mut errors) = (0usize, 0usize);
    let mut crashes = Vec::new();
    let mut bad_messages = Vec::new();
    // The suite is one process: silence panics of this thread only (they are counted below),
    // so other tests' failures still print.
    thread_local!(static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) });
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !QUIET.with(|q| q.get()) {
            hook(info)
        }
    }));
    QUIET.with(|q| q.set(true));
    for i in 0..iters {
        let (name, src) = &seeds[i % seeds.len()];
        let input = mutate(src, &mut rng);
        let result = catch_unwind(AssertUnwindSafe(|| {
            if name.ends_with(".toml") {
                let p = tmp.path("m.toml");
                std::fs::write(&p, &input).unwrap();
                manifest::load(&p, &options).map(|s| s.triangles.len())
            } else {
                gltf_loader::load_from_bytes(&input, Path::new(name), None, &options)
                    .map(|s| s.triangles.len())
            }
        }));
        match result {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                errors += 1;
                let msg = e.to_string();
                if msg.is_empty() || msg.contains('\n') {
                    bad_messages.push(msg);
                }
            }
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                if let Some(dir) = std::env::var_os("EYERAYS_FUZZ_DUMP") {
                    let _ =
                        std::fs::write(Path::new(&dir).join(format!("crash-{i}-{name}")), &input);
                }
                crashes.push((i, *name, msg));
            }
        }
    }
    QUIET.with(|q| q.set(false));
    eprintln!(
        "fuzz: {iters} executions, {ok} loaded, {errors} clean errors, {} panics",
        crashes.len()
    );
    assert!(
        crashes.is_empty(),
        "panics (iteration, seed, message): {crashes:?}"
    );
    assert!(
        bad_messages.is_empty(),
        "errors must be one line: {:?}",
        &bad_messages[..bad_messages.len().min(3)]
    );
    assert_eq!(ok + errors, iters);
}
