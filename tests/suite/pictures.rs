//! The pictures in docs/images cannot go stale: `ci/pictures.sh` renders every one of them
//! afresh, and each must equal the committed file byte for byte. The one exception is the
//! viewer's screenshot (`ci/viewer-screenshot.sh`): a capture of a live window depends on font
//! rasterisation and timing, so `viewer::real_window_shows_the_ray_cast_scene` checks what the
//! window shows instead.

/// Pictures in docs/images that are captured, not rendered.
const SCREENSHOTS: &[&str] = &["viewer.png"];

use crate::common;

#[test]
fn committed_pictures_equal_fresh_renders() {
    let tmp = common::TempDir::new("pictures");
    let out = std::process::Command::new("bash")
        .arg(common::repo().join("ci/pictures.sh"))
        .arg(tmp.dir())
        .env("EYERAYS_BIN", env!("CARGO_BIN_EXE_eyerays"))
        .env("EYERAYS_SCENE_PATH", common::shared_scenes())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = common::repo().join("docs/images");
    let mut names: Vec<_> = std::fs::read_dir(&committed)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| !SCREENSHOTS.iter().any(|s| n == *s))
        .collect();
    names.sort();
    let stale: Vec<String> = names
        .iter()
        .filter(|n| {
            std::fs::read(committed.join(n)).unwrap()
                != std::fs::read(tmp.dir().join(n)).unwrap_or_default()
        })
        .map(|n| n.to_string_lossy().into_owned())
        .collect();
    assert!(
        stale.is_empty(),
        "docs/images differs from a fresh render in {stale:?}: run ci/pictures.sh"
    );
}
