//! The scene list: the built-in Cornell box, then every manifest and glTF file in the
//! directories the viewer was given (the repository's `scenes/` and the scene path), sorted by
//! name within each directory.

use std::path::{Path, PathBuf};

/// One entry of the scene drop-down.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SceneSource {
    /// The built-in Cornell box.
    CornellBox,
    File(PathBuf),
}

impl SceneSource {
    /// The name shown in the list: "Cornell box (built-in)" or the file name.
    pub fn label(&self) -> String {
        match self {
            SceneSource::CornellBox => "Cornell box (built-in)".into(),
            SceneSource::File(p) => p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| p.display().to_string()),
        }
    }

    pub fn path(&self) -> Option<&Path> {
        match self {
            SceneSource::CornellBox => None,
            SceneSource::File(p) => Some(p),
        }
    }
}

/// Whether `path` names a scene eyerays loads (by extension, as the loader decides).
pub fn is_scene_file(path: &Path) -> bool {
    matches!(
        path.extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref(),
        Some("toml" | "gltf" | "glb")
    )
}

/// The Cornell box, then the scene files directly in each of `dirs` and in their immediate
/// subdirectories (where third-party scenes keep a `glTF/` folder), in order, without
/// duplicates. Unreadable directories are skipped: the list is a convenience, and Open… and
/// drag-and-drop reach any file.
pub fn scan(dirs: &[PathBuf]) -> Vec<SceneSource> {
    let mut out = vec![SceneSource::CornellBox];
    for dir in dirs {
        let mut found = Vec::new();
        collect(dir, 2, &mut found);
        found.sort();
        for p in found {
            let s = SceneSource::File(p);
            if !out.contains(&s) {
                out.push(s);
            }
        }
    }
    out
}

fn collect(dir: &Path, depth: u32, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if depth > 0 {
                collect(&p, depth - 1, out);
            }
        } else if is_scene_file(&p) {
            out.push(p);
        }
    }
}
