//! glTF 2.0 loading (`.gltf` with external or `data:` buffers, and `.glb`) into a [`Scene`].
//!
//! Parsing and schema validation come from the `gltf` crate; buffers and accessors are read
//! here with every offset, stride and count checked against the real bytes before anything is
//! allocated from them, so a malformed file is an error naming the element, never a panic.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4Swizzles};
use gltf::json::validation::Validate;

use super::{
    AlphaMode, Filter, Image, Light, LightKind, LoadOptions, Material, Sampler, Scene, TextureRef,
    Triangle, Wrap,
};
use crate::camera::Camera;
use crate::error::{Error, Result};

/// Extensions eyerays can honour when a file lists them as required.
pub const SUPPORTED_REQUIRED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_texture_transform",
    "KHR_mesh_quantization",
    "EXT_texture_webp",
    "EXT_meshopt_compression",
];

/// Deepest node hierarchy accepted (also bounds the loader's recursion).
pub const MAX_NODE_DEPTH: usize = 256;

/// Largest base-colour image side accepted, checked from the header before decoding.
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// Largest decoded image accepted (bytes of RGBA8).
pub const MAX_IMAGE_BYTES: u64 = 256 << 20;
/// Largest decoded size of all of a scene's images together (bytes of RGBA8), checked from the
/// headers before any image is decoded. An image's mip chain has fewer texels than its level 0 (a third as many for a
/// square, almost as many for a 1-texel strip), so with the chains the texel array stays below
/// 2³¹ texels, the most the CPU's vector gathers (signed 32-bit indices) can address.
pub const MAX_SCENE_IMAGE_BYTES: u64 = 4 << 30;
const _: () = assert!(2 * (MAX_SCENE_IMAGE_BYTES / 4) <= i32::MAX as u64 + 1);
/// Largest buffer eyerays allocates from a size the file states rather than from data it holds
/// (an EXT_meshopt_compression fallback buffer, a sparse accessor without a bufferView).
pub const MAX_DECLARED_BYTES: usize = 1 << 30;

/// Loads a `.gltf` or `.glb` file.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    load_from_bytes(&bytes, path, path.parent(), options)
}

/// Loads glTF from memory; `base_dir` resolves relative buffer URIs (none: only `data:`/GLB).
pub fn load_from_bytes(
    bytes: &[u8],
    path: &Path,
    base_dir: Option<&Path>,
    options: &LoadOptions,
) -> Result<Scene> {
    let gltf = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| Error::gltf(path, "file", format!("not a readable glTF: {e}")))?;
    let root = gltf.document.as_json();
    for (i, ext) in root.extensions_required.iter().enumerate() {
        if !SUPPORTED_REQUIRED_EXTENSIONS.contains(&ext.as_str()) {
            return Err(Error::gltf(
                path,
                format!("extensionsRequired[{i}]"),
                format!("required extension {ext} is not supported"),
            ));
        }
    }
    precheck(root, path)?;
    let mut first_error = None;
    root.validate(root, gltf::json::Path::new, &mut |p, e| {
        let element = p().to_string();
        // Required extensions were checked against eyerays' own list above (the gltf crate
        // knows none of KHR_mesh_quantization, which eyerays reads itself).
        if first_error.is_none() && !element.starts_with("extensionsRequired") {
            first_error = Some((element, e.to_string()));
        }
    });
    if let Some((element, message)) = first_error {
        return Err(Error::gltf(path, element, message));
    }
    let mut buffers = load_buffers(&gltf, path, base_dir)?;
    decode_meshopt(root, &mut buffers, path)?;
    let mut loader = Loader {
        path,
        buffers: &buffers,
        scene: Scene {
            source: path.to_path_buf(),
            triangles: vec![],
            materials: gltf.document.materials().map(material).collect(),
            images: vec![],
            lights: vec![],
            cameras: vec![],
            background: Vec3::ZERO,
            source_bytes: buffers.iter().map(|b| b.len() as u64).sum(),
            warnings: vec![],
            decode_seconds: 0.0,
        },
        default_material: None,
    };
    let scene = gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next());
    let scene_element = scene
        .as_ref()
        .map_or("scenes".to_string(), |sc| format!("scenes[{}]", sc.index()));
    if let Some(scene) = scene {
        let mut on_path = vec![false; gltf.document.nodes().len()];
        for node in scene.nodes() {
            loader.visit(&node, Mat4::IDENTITY, &mut on_path, 0)?;
        }
    }
    if loader.scene.triangles.is_empty() {
        let skipped = loader.scene.warnings.len();
        return Err(Error::gltf(
            path,
            scene_element,
            format!("the scene has no triangles to render ({skipped} primitive(s) or object(s) skipped)"),
        ));
    }
    let mut scene = loader.scene;
    let t = std::time::Instant::now();
    decode_used_images(
        &gltf.document,
        &buffers,
        path,
        base_dir,
        options,
        &mut scene,
    )?;
    scene.decode_seconds = t.elapsed().as_secs_f64();
    Ok(scene)
}

/// Decodes exactly the images that the base colour of a used material samples (each once), and
/// renumbers the materials' texture references to them.
fn decode_used_images(
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
    path: &Path,
    base_dir: Option<&Path>,
    options: &LoadOptions,
    scene: &mut Scene,
) -> Result<()> {
    if options.no_textures {
        for m in &mut scene.materials {
            m.base_color_texture = None;
            m.emissive_texture = None;
        }
        for t in &mut scene.triangles {
            t.uvs = None;
        }
        return Ok(());
    }
    let mut used = vec![false; scene.materials.len()];
    for t in &scene.triangles {
        used[t.material as usize] = true;
    }
    // Each image once, in order of first use; decoded in parallel.
    let images: Vec<gltf::Image> = doc.images().collect();
    let mut order: Vec<(u32, String)> = Vec::new();
    let mut remap: std::collections::BTreeMap<u32, u32> = Default::default();
    for (mi, m) in scene.materials.iter_mut().enumerate() {
        // Emissive images only where the emission factor is not zero (else they add nothing).
        if m.emissive == [0.0; 3] {
            m.emissive_texture = None;
        }
        if !used[mi] {
            m.base_color_texture = None;
            m.emissive_texture = None;
            continue;
        }
        let name = m.name.clone();
        for (role, slot) in [
            ("base colour", &mut m.base_color_texture),
            ("emission", &mut m.emissive_texture),
        ] {
            let Some(tex) = slot else {
                continue;
            };
            // The core `source` is validated by the gltf crate, an EXT_texture_webp one is not.
            if tex.image as usize >= images.len() {
                return Err(Error::gltf(
                    path,
                    format!("materials[{mi}]"),
                    format!(
                        "{role} texture refers to image {} of {}",
                        tex.image,
                        images.len()
                    ),
                ));
            }
            let next = remap.len() as u32;
            let new = *remap.entry(tex.image).or_insert_with(|| {
                let gi = &images[tex.image as usize];
                let element = format!(
                    "images[{}]{} ({role} of material '{name}')",
                    gi.index(),
                    gi.name().map(|n| format!(" '{n}'")).unwrap_or_default(),
                );
                order.push((tex.image, element));
                next
            });
            tex.image = new;
        }
    }
    use rayon::prelude::*;
    // The images' decoded sizes from their headers, against the scene's limit, before any is
    // decoded. A header that cannot be read, or an image over the limit of one image, counts
    // nothing here: its decode reports it (or the placeholder replaces it) below.
    let limit = options
        .image_bytes_limit
        .unwrap_or(MAX_SCENE_IMAGE_BYTES)
        .min(MAX_SCENE_IMAGE_BYTES);
    // Where each image's bytes are, found once for both passes (a data: URI's base64 decoded
    // once, a buffer view's bytes borrowed).
    let sources: Vec<Result<ImageSource>> = order
        .par_iter()
        .map(|(gi, element)| image_source(&images[*gi as usize], buffers, path, base_dir, element))
        .collect();
    let sizes: Vec<u64> = sources
        .par_iter()
        .map(|src| {
            src.as_ref()
                .ok()
                .and_then(ImageSource::dimensions)
                .map(|(w, h)| w as u64 * h as u64 * 4)
                .filter(|&b| b <= MAX_IMAGE_BYTES)
                .unwrap_or(0)
        })
        .collect();
    let mut total = 0u64;
    for (b, (_, element)) in sizes.iter().zip(&order) {
        total += b;
        if total > limit {
            return Err(Error::gltf(
                path,
                element,
                format!(
                    "the scene's images decode to more than {} MiB with this one; refused before decoding",
                    limit >> 20
                ),
            ));
        }
    }
    let decoded: Vec<Result<Image>> = sources
        .into_par_iter()
        .zip(&order)
        .map(|(src, (gi, element))| {
            let gi = &images[*gi as usize];
            let name = gi
                .name()
                .or(match gi.source() {
                    gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => Some(uri),
                    _ => None,
                })
                .unwrap_or("image")
                .to_string();
            src.and_then(|src| src.bytes(path, element))
                .and_then(|bytes| decode_image(&bytes, path, element))
                .map(|img| Image { name, ..img })
        })
        .collect();
    for d in decoded {
        let image = match d {
            Ok(img) => img,
            Err(e) if options.texture_placeholder => {
                scene
                    .warnings
                    .push(format!("{e}; using a magenta placeholder"));
                Image {
                    name: "placeholder".into(),
                    width: 1,
                    height: 1,
                    texels: vec![u32::from_le_bytes([255, 0, 255, 255])],
                }
            }
            Err(e) => return Err(e),
        };
        scene.images.push(image);
    }
    Ok(())
}

/// Where an image's encoded bytes are: in a glTF buffer, decoded from a `data:` URI, or in a
/// file beside the glTF (read only when the image is decoded).
enum ImageSource<'a> {
    Slice(&'a [u8]),
    Owned(Vec<u8>),
    File(PathBuf),
}

impl<'a> ImageSource<'a> {
    /// The width and height the image's header states, without decoding it (of a file, only
    /// its header is read); `None` where the header cannot be read (the decode reports it).
    fn dimensions(&self) -> Option<(u32, u32)> {
        match self {
            ImageSource::File(file) => image::ImageReader::open(file)
                .and_then(|r| r.with_guessed_format())
                .ok()?
                .into_dimensions()
                .ok(),
            ImageSource::Slice(b) => dimensions_of(b),
            ImageSource::Owned(b) => dimensions_of(b),
        }
    }

    /// The encoded bytes, reading a file.
    fn bytes(self, path: &Path, element: &str) -> Result<Cow<'a, [u8]>> {
        Ok(match self {
            ImageSource::Slice(b) => Cow::Borrowed(b),
            ImageSource::Owned(b) => Cow::Owned(b),
            ImageSource::File(file) => Cow::Owned(read_file(&file, path, element)?),
        })
    }
}

/// The width and height the header of encoded image bytes states.
fn dimensions_of(bytes: &[u8]) -> Option<(u32, u32)> {
    image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .ok()?
        .into_dimensions()
        .ok()
}

/// Where `image`'s bytes are ([`ImageSource`]); an error names `element` of the glTF at `path`.
fn image_source<'a>(
    image: &gltf::Image,
    buffers: &'a [Vec<u8>],
    path: &Path,
    base_dir: Option<&Path>,
    element: &str,
) -> Result<ImageSource<'a>> {
    match image.source() {
        gltf::image::Source::View { view, .. } => {
            let b = &buffers[view.buffer().index()];
            let end = view
                .offset()
                .checked_add(view.length())
                .filter(|&e| e <= b.len());
            match end {
                Some(end) => Ok(ImageSource::Slice(&b[view.offset()..end])),
                None => Err(Error::gltf(
                    path,
                    element,
                    "bufferView extends past its buffer",
                )),
            }
        }
        gltf::image::Source::Uri { uri, .. } if uri.starts_with("data:") => {
            read_uri(uri, path, base_dir, element).map(ImageSource::Owned)
        }
        gltf::image::Source::Uri { uri, .. } => {
            uri_file(uri, path, base_dir, element).map(ImageSource::File)
        }
    }
}

/// Decodes PNG, JPEG or WebP into RGBA8; the header's size is checked against the limits first.
/// 8-bit RGBA images decode straight into the texels and 8-bit RGB ones through one buffer of
/// their own; other formats go through the `image` crate's conversion (a copy more).
pub(crate) fn decode_image(bytes: &[u8], path: &Path, element: &str) -> Result<Image> {
    use image::{ColorType, ImageDecoder};
    let err = |m: String| Error::gltf(path, element, m);
    let decoded = |e: image::ImageError| err(format!("cannot decode image: {e}"));
    let mut decoder = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| err(format!("cannot read image: {e}")))?
        .into_decoder()
        .map_err(decoded)?;
    let (w, h) = decoder.dimensions();
    if w == 0
        || h == 0
        || w > MAX_IMAGE_SIDE
        || h > MAX_IMAGE_SIDE
        || w as u64 * h as u64 * 4 > MAX_IMAGE_BYTES
    {
        return Err(err(format!(
            "image is {w}x{h}, beyond the limit ({MAX_IMAGE_SIDE} per side, {} MiB decoded); refused before decoding",
            MAX_IMAGE_BYTES >> 20
        )));
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE);
    limits.max_image_height = Some(MAX_IMAGE_SIDE);
    limits.max_alloc = Some(MAX_IMAGE_BYTES * 2);
    // As `ImageReader::decode` does: the decoded buffer counts against the allocation limit.
    limits
        .reserve(decoder.total_bytes())
        .and_then(|()| decoder.set_limits(limits))
        .map_err(decoded)?;
    let n = w as usize * h as usize;
    let texels = match decoder.color_type() {
        ColorType::Rgba8 => {
            let mut texels = vec![0u32; n];
            decoder
                .read_image(bytemuck::cast_slice_mut(&mut texels))
                .map_err(decoded)?;
            // The bytes are R, G, B, A: a no-op on little-endian machines.
            texels.iter_mut().for_each(|t| *t = u32::from_le(*t));
            texels
        }
        ColorType::Rgb8 => {
            let mut rgb = vec![0u8; n * 3];
            decoder.read_image(&mut rgb).map_err(decoded)?;
            rgb.chunks_exact(3)
                .map(|p| u32::from_le_bytes([p[0], p[1], p[2], 255]))
                .collect()
        }
        _ => image::DynamicImage::from_decoder(decoder)
            .map_err(decoded)?
            .into_rgba8()
            .pixels()
            .map(|p| u32::from_le_bytes(p.0))
            .collect(),
    };
    Ok(Image {
        name: String::new(),
        width: w,
        height: h,
        texels,
    })
}

/// Checks what the `gltf` crate dereferences without checking, before its validation runs: its
/// POSITION validation indexes the accessor array directly, and `Image::source` unwraps the
/// `mimeType` of a bufferView image and the `uri` of any other (both found by fuzzing).
fn precheck(root: &gltf::json::Root, path: &Path) -> Result<()> {
    let accessors = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let element = format!("meshes[{m}].primitives[{p}]");
            for index in prim.attributes.values().chain(prim.indices.iter()) {
                if index.value() >= accessors {
                    return Err(Error::gltf(
                        path,
                        element,
                        format!("refers to accessor {} of {accessors}", index.value()),
                    ));
                }
            }
        }
    }
    for (i, img) in root.images.iter().enumerate() {
        let element = format!("images[{i}]");
        match (&img.buffer_view, &img.uri, &img.mime_type) {
            (Some(_), _, None) => {
                return Err(Error::gltf(
                    path,
                    element,
                    "bufferView image without mimeType",
                ))
            }
            (None, None, _) => {
                return Err(Error::gltf(
                    path,
                    element,
                    "image has neither uri nor bufferView",
                ))
            }
            _ => {}
        }
    }
    Ok(())
}

/// EXT_meshopt_compression: decodes every compressed bufferView (meshoptimizer's vertex and
/// index codecs and filters) into the bytes of its (fallback) buffer, after checking each range
/// against the buffers, so accessors then read them as any view.
fn decode_meshopt(root: &gltf::json::Root, buffers: &mut [Vec<u8>], path: &Path) -> Result<()> {
    for (i, view) in root.buffer_views.iter().enumerate() {
        let Some(ext) = view
            .extensions
            .as_ref()
            .and_then(|e| e.others.get("EXT_meshopt_compression"))
        else {
            continue;
        };
        let element = format!("bufferViews[{i}].extensions.EXT_meshopt_compression");
        let err = |m: String| Error::gltf(path, &element, m);
        let num = |k: &str| ext.get(k).and_then(|v| v.as_u64()).map(|v| v as usize);
        let (Some(src_buffer), Some(len), Some(stride), Some(count)) = (
            num("buffer"),
            num("byteLength"),
            num("byteStride"),
            num("count"),
        ) else {
            return Err(err("needs buffer, byteLength, byteStride and count".into()));
        };
        let src_offset = num("byteOffset").unwrap_or(0);
        let mode = ext.get("mode").and_then(|v| v.as_str()).unwrap_or("");
        let filter = ext.get("filter").and_then(|v| v.as_str()).unwrap_or("NONE");
        let src = buffers
            .get(src_buffer)
            .and_then(|b| b.get(src_offset..src_offset.checked_add(len)?))
            .ok_or_else(|| {
                err(format!(
                    "source range {src_offset}+{len} is outside buffers[{src_buffer}]"
                ))
            })?
            .to_vec();
        let size = count
            .checked_mul(stride)
            .filter(|&n| n <= view.byte_length.0 as usize && stride > 0 && stride <= 256)
            .ok_or_else(|| {
                err(format!(
                    "{count} elements of {stride} bytes do not fit the view's {} bytes",
                    view.byte_length.0
                ))
            })?;
        if mode == "TRIANGLES" && count % 3 != 0 {
            return Err(err(format!(
                "TRIANGLES count {count} is not a multiple of 3"
            )));
        }
        // The destination is checked before anything is decoded or allocated.
        let target = view.buffer.value();
        let start = view.byte_offset.map_or(0, |o| o.0 as usize);
        let in_range = buffers
            .get(target)
            .is_some_and(|b| start.checked_add(size).is_some_and(|end| end <= b.len()));
        if !in_range {
            return Err(err(format!(
                "the view's range is outside buffers[{target}]"
            )));
        }
        use meshopt::ffi;
        type Decoder =
            unsafe extern "C" fn(*mut std::ffi::c_void, usize, usize, *const u8, usize) -> i32;
        type Filter = unsafe extern "C" fn(*mut std::ffi::c_void, usize, usize);
        let decoder: Decoder = match mode {
            "ATTRIBUTES" if stride % 4 == 0 => ffi::meshopt_decodeVertexBuffer,
            "TRIANGLES" if stride == 2 || stride == 4 => ffi::meshopt_decodeIndexBuffer,
            "INDICES" if stride == 2 || stride == 4 => ffi::meshopt_decodeIndexSequence,
            _ => {
                return Err(err(format!(
                    "mode '{mode}' with byteStride {stride} is not valid"
                )))
            }
        };
        let filter: Option<Filter> = match (filter, stride) {
            ("NONE", _) => None,
            ("OCTAHEDRAL", 4 | 8) => Some(ffi::meshopt_decodeFilterOct),
            ("QUATERNION", 8) => Some(ffi::meshopt_decodeFilterQuat),
            ("EXPONENTIAL", _) if stride % 4 == 0 => Some(ffi::meshopt_decodeFilterExp),
            _ => {
                return Err(err(format!(
                    "filter '{filter}' with byteStride {stride} is not valid"
                )))
            }
        };
        // Four-byte words: the decoders and filters write u16, u32 and i16 values in place.
        let mut words = vec![0u32; size.div_ceil(4)];
        let out_ptr = words.as_mut_ptr().cast::<std::ffi::c_void>();
        // SAFETY: `words` holds at least count × stride bytes, 4-byte aligned, the elements
        // meshoptimizer writes (stride ≤ 256, a multiple of 4 for vertices, 2 or 4 for
        // indices, and count a multiple of 3 for triangles, which its decoder asserts); `src`
        // is a live slice of its stated length. The decoders check the encoded data and return
        // non-zero for malformed input; the filters rewrite the decoded bytes in place.
        let rc = unsafe { decoder(out_ptr, count, stride, src.as_ptr(), src.len()) };
        if rc != 0 {
            return Err(err(format!(
                "the {mode} data do not decode (meshoptimizer error {rc})"
            )));
        }
        if let Some(f) = filter {
            // SAFETY: as above.
            unsafe { f(out_ptr, count, stride) };
        }
        let out: &[u8] = &bytemuck::cast_slice(&words)[..size];
        buffers[target][start..start + size].copy_from_slice(out);
    }
    Ok(())
}

fn load_buffers(gltf: &gltf::Gltf, path: &Path, base_dir: Option<&Path>) -> Result<Vec<Vec<u8>>> {
    let mut out = Vec::new();
    for buffer in gltf.document.buffers() {
        let element = format!("buffers[{}]", buffer.index());
        let meshopt_fallback = buffer
            .extension_value("EXT_meshopt_compression")
            .and_then(|v| v.get("fallback"))
            .and_then(|v| v.as_bool())
            == Some(true);
        let data = match buffer.source() {
            // EXT_meshopt_compression: a buffer without data of its own (not the GLB BIN chunk)
            // that only compressed views decode into.
            gltf::buffer::Source::Bin if meshopt_fallback => {
                if buffer.length() > MAX_DECLARED_BYTES {
                    return Err(Error::gltf(
                        path,
                        &element,
                        format!(
                            "a meshopt fallback buffer of {} bytes exceeds the {MAX_DECLARED_BYTES}-byte limit",
                            buffer.length()
                        ),
                    ));
                }
                vec![0u8; buffer.length()]
            }
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                Error::gltf(
                    path,
                    &element,
                    "refers to a GLB BIN chunk the file does not have",
                )
            })?,
            gltf::buffer::Source::Uri(uri) => read_uri(uri, path, base_dir, &element)?,
        };
        let declared = buffer.length();
        if data.len() < declared {
            return Err(Error::gltf(
                path,
                &element,
                format!("declares {declared} bytes but holds {}", data.len()),
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// Reads a `data:` URI or a file relative to `base_dir`.
pub(crate) fn read_uri(
    uri: &str,
    path: &Path,
    base_dir: Option<&Path>,
    element: &str,
) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) = rest
            .split_once(";base64,")
            .ok_or_else(|| Error::gltf(path, element, "data: URI is not base64"))?;
        return base64::engine::general_purpose::STANDARD
            .decode(payload)
            .map_err(|e| Error::gltf(path, element, format!("bad base64 in data: URI: {e}")));
    }
    read_file(&uri_file(uri, path, base_dir, element)?, path, element)
}

/// The bytes of `file`, which `element` of the glTF at `path` names.
fn read_file(file: &Path, path: &Path, element: &str) -> Result<Vec<u8>> {
    std::fs::read(file).map_err(|e| {
        Error::gltf(
            path,
            element,
            format!("cannot read '{}': {e}", file.display()),
        )
    })
}

/// The local file an external (not `data:`) URI names, beside the glTF.
fn uri_file(uri: &str, path: &Path, base_dir: Option<&Path>, element: &str) -> Result<PathBuf> {
    if uri.contains("://") {
        return Err(Error::gltf(
            path,
            element,
            format!("URI '{uri}' is not a local file"),
        ));
    }
    let dir = base_dir.ok_or_else(|| {
        Error::gltf(
            path,
            element,
            format!("external file '{uri}' cannot be resolved here"),
        )
    })?;
    Ok(dir.join(percent_decode(uri)))
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Ok(v) = u8::from_str_radix(&s[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The image a texture samples: its `EXT_texture_webp` source where it has one (eyerays
/// decodes WebP), else its core `source`; `None` for a texture with neither.
fn texture_image(tex: &gltf::Texture) -> Option<u32> {
    let webp = tex
        .extension_value("EXT_texture_webp")
        .and_then(|v| v.get("source"))
        .and_then(|v| v.as_u64())
        .map(|i| i.min(u32::MAX as u64) as u32);
    webp.or_else(|| tex.source().map(|img| img.index() as u32))
}

fn material(m: gltf::Material) -> Material {
    let pbr = m.pbr_metallic_roughness();
    let base_color_texture = pbr.base_color_texture().and_then(texture_ref);
    let strength = m.emissive_strength().unwrap_or(1.0);
    let emissive = m.emissive_factor().map(|c| c * strength);
    let emissive_texture = m.emissive_texture().and_then(texture_ref);
    Material {
        base_color_texture,
        name: m
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("material {}", m.index().unwrap_or(0))),
        base_color: pbr.base_color_factor(),
        alpha_mode: match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask,
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        },
        alpha_cutoff: m.alpha_cutoff().unwrap_or(0.5),
        double_sided: m.double_sided(),
        emissive,
        emissive_texture,
    }
}

/// A texture reference of a material: image, sampler, coordinate set and transform.
fn texture_ref(info: gltf::texture::Info) -> Option<TextureRef> {
    let tex = info.texture();
    let image = texture_image(&tex)?;
    let smp = tex.sampler();
    let wrap = |w: gltf::texture::WrappingMode| match w {
        gltf::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
    };
    use gltf::texture::{MagFilter, MinFilter};
    let filter = match (smp.mag_filter(), smp.min_filter()) {
        (Some(MagFilter::Nearest), _) => Filter::Nearest,
        (Some(MagFilter::Linear), _) => Filter::Linear,
        (
            None,
            Some(
                MinFilter::Nearest
                | MinFilter::NearestMipmapNearest
                | MinFilter::NearestMipmapLinear,
            ),
        ) => Filter::Nearest,
        _ => Filter::Linear,
    };
    let (tex_coord, transform) = match info.texture_transform() {
        Some(t) => {
            let [ox, oy] = t.offset();
            let [sx, sy] = t.scale();
            let (sin, cos) = t.rotation().sin_cos();
            (
                t.tex_coord().unwrap_or(info.tex_coord()),
                // KHR_texture_transform: T · R · S.
                [[sx * cos, sy * sin, ox], [-sx * sin, sy * cos, oy]],
            )
        }
        None => (info.tex_coord(), super::IDENTITY_UV_TRANSFORM),
    };
    Some(TextureRef {
        image,
        sampler: Sampler {
            wrap_s: wrap(smp.wrap_s()),
            wrap_t: wrap(smp.wrap_t()),
            filter,
        },
        tex_coord,
        transform,
    })
}

struct Loader<'a> {
    path: &'a Path,
    buffers: &'a [Vec<u8>],
    scene: Scene,
    default_material: Option<u32>,
}

impl Loader<'_> {
    fn err(&self, element: impl Into<String>, message: impl Into<String>) -> Error {
        Error::gltf(self.path, element, message)
    }

    fn visit(
        &mut self,
        node: &gltf::Node,
        parent: Mat4,
        on_path: &mut [bool],
        depth: usize,
    ) -> Result<()> {
        let i = node.index();
        if on_path[i] {
            return Err(self.err(format!("nodes[{i}]"), "node hierarchy has a cycle"));
        }
        if depth >= MAX_NODE_DEPTH {
            return Err(self.err(
                format!("nodes[{i}]"),
                format!("node hierarchy deeper than {MAX_NODE_DEPTH}"),
            ));
        }
        on_path[i] = true;
        let world_from_object = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !world_from_object.is_finite() {
            return Err(self.err(format!("nodes[{i}]"), "transform is not finite"));
        }
        if let Some(mesh) = node.mesh() {
            self.mesh(&mesh, &world_from_object)?;
        }
        if let Some(light) = node.light() {
            self.light(&light, &world_from_object, i);
        }
        if let Some(camera) = node.camera() {
            self.camera(&camera, &world_from_object);
        }
        for child in node.children() {
            self.visit(&child, world_from_object, on_path, depth + 1)?;
        }
        on_path[i] = false;
        Ok(())
    }

    fn light(&mut self, light: &gltf::khr_lights_punctual::Light, m: &Mat4, node: usize) {
        let position = m.w_axis.xyz();
        let direction = m.transform_vector3(-Vec3::Z).normalize_or_zero();
        // Candela to watts: Φ = 4π · intensity · colour.
        let power = Vec3::from(light.color()) * light.intensity() * 4.0 * std::f32::consts::PI;
        let kind = match light.kind() {
            gltf::khr_lights_punctual::Kind::Point => LightKind::Point,
            gltf::khr_lights_punctual::Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => LightKind::SmoothSpot {
                direction,
                inner: inner_cone_angle,
                outer: outer_cone_angle,
            },
            gltf::khr_lights_punctual::Kind::Directional => {
                if direction == Vec3::ZERO {
                    self.scene.warnings.push(format!(
                        "nodes[{node}]: directional light skipped (its node transform has no direction)"
                    ));
                    return;
                }
                // Illuminance in lux: E = intensity · colour.
                let irradiance = Vec3::from(light.color()) * light.intensity();
                self.scene
                    .lights
                    .push(Light::directional(direction, irradiance));
                return;
            }
        };
        self.scene.lights.push(Light {
            position,
            power,
            kind,
        });
    }

    fn camera(&mut self, camera: &gltf::Camera, m: &Mat4) {
        let eye = m.w_axis.xyz();
        let forward = m.transform_vector3(-Vec3::Z).normalize_or_zero();
        let up = m.transform_vector3(Vec3::Y).normalize_or_zero();
        let target = eye + forward;
        let c = match camera.projection() {
            gltf::camera::Projection::Perspective(p) => Camera {
                eye,
                target,
                up,
                vfov: p.yfov(),
                ortho_half_height: None,
            },
            // ymag is half the view's height (glTF 2.0 §5.13); the render size's aspect ratio
            // decides the width, as for perspective cameras.
            gltf::camera::Projection::Orthographic(o) => {
                Camera::orthographic(eye, target, up, o.ymag())
            }
        };
        self.scene.cameras.push(c);
    }

    fn material_index(&mut self, m: Option<usize>) -> u32 {
        match m {
            Some(i) => i as u32,
            None => *self.default_material.get_or_insert_with(|| {
                self.scene.materials.push(Material::default());
                (self.scene.materials.len() - 1) as u32
            }),
        }
    }

    fn mesh(&mut self, mesh: &gltf::Mesh, world_from_object: &Mat4) -> Result<()> {
        let normal_from_object = Mat3::from_mat4(*world_from_object).inverse().transpose();
        for prim in mesh.primitives() {
            let element = format!("meshes[{}].primitives[{}]", mesh.index(), prim.index());
            use gltf::mesh::Mode;
            let mode = prim.mode();
            if matches!(
                mode,
                Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
            ) {
                self.scene.warnings.push(format!(
                    "{element}: {mode:?} primitive skipped (not triangles)"
                ));
                continue;
            }
            let pos_acc = prim
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| self.err(&element, "has no POSITION attribute"))?;
            let positions = self.read_vec3(&pos_acc, "POSITION")?;
            let normals = match prim.get(&gltf::Semantic::Normals) {
                Some(acc) => {
                    let n = self.read_vec3(&acc, "NORMAL")?;
                    if n.len() != positions.len() {
                        return Err(self.err(&element, "NORMAL and POSITION counts differ"));
                    }
                    Some(n)
                }
                None => None,
            };
            let indices: Vec<u32> = match prim.indices() {
                Some(acc) => self.read_indices(&acc, positions.len(), &element)?,
                None => (0..positions.len() as u32).collect(),
            };
            let tris = assemble(mode, &indices);
            if mode == Mode::Triangles && !indices.len().is_multiple_of(3) {
                self.scene.warnings.push(format!(
                    "{element}: {} trailing indices ignored (count not a multiple of 3)",
                    indices.len() % 3
                ));
            }
            let material = self.material_index(prim.material().index());
            // One coordinate set per triangle: the base colour's, else the emission's (an
            // emissive texture on another set than the base colour's is left out, with a warning).
            let mat = &self.scene.materials[material as usize];
            let emits = mat.emissive != [0.0; 3];
            let uv_set = match (
                mat.base_color_texture,
                mat.emissive_texture.filter(|_| emits),
            ) {
                (Some(b), Some(e)) if b.tex_coord != e.tex_coord => {
                    self.scene.warnings.push(format!(
                        "materials[{material}]: emissive texture on TEXCOORD_{} left out (the base colour uses TEXCOORD_{})",
                        e.tex_coord, b.tex_coord
                    ));
                    self.scene.materials[material as usize].emissive_texture = None;
                    Some(b)
                }
                (Some(b), _) => Some(b),
                // This primitive's triangles then take the factor alone (no coordinates).
                (None, Some(e)) if prim.get(&gltf::Semantic::TexCoords(e.tex_coord)).is_none() => {
                    self.scene.warnings.push(format!(
                        "{element}: emissive texture left out here (no TEXCOORD_{})",
                        e.tex_coord
                    ));
                    None
                }
                (None, e) => e,
            };
            let uvs = match uv_set {
                Some(tex) => {
                    let acc = prim
                        .get(&gltf::Semantic::TexCoords(tex.tex_coord))
                        .ok_or_else(|| {
                            self.err(
                                &element,
                                format!("textured material needs TEXCOORD_{}", tex.tex_coord),
                            )
                        })?;
                    let uv = self.read_vec2(&acc)?;
                    if uv.len() != positions.len() {
                        return Err(self.err(&element, "TEXCOORD and POSITION counts differ"));
                    }
                    Some(uv)
                }
                None => None,
            };
            self.scene.triangles.reserve(tris.len());
            for [a, b, c] in tris {
                let p =
                    [a, b, c].map(|i| world_from_object.transform_point3(positions[i as usize]));
                let geometric = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                let n = match &normals {
                    Some(n) => [a, b, c].map(|i| {
                        let v = (normal_from_object * n[i as usize]).normalize_or_zero();
                        if v == Vec3::ZERO || !v.is_finite() {
                            geometric
                        } else {
                            v
                        }
                    }),
                    None => [geometric; 3],
                };
                self.scene.triangles.push(Triangle {
                    positions: p,
                    normals: n,
                    uvs: uvs.as_ref().map(|uv| [a, b, c].map(|i| uv[i as usize])),
                    material,
                });
            }
        }
        Ok(())
    }

    fn read_vec3(&self, acc: &gltf::Accessor, semantic: &str) -> Result<Vec<Vec3>> {
        Ok(self
            .read_floats::<3>(acc, semantic)?
            .into_iter()
            .map(Vec3::from)
            .collect())
    }

    fn read_vec2(&self, acc: &gltf::Accessor) -> Result<Vec<Vec2>> {
        Ok(self
            .read_floats::<2>(acc, "TEXCOORD")?
            .into_iter()
            .map(Vec2::from)
            .collect())
    }

    /// An attribute of `N` components as f32: float, or the integer types of
    /// KHR_mesh_quantization (normalized as glTF 2.0 §3.11 says, or plain integer values).
    fn read_floats<const N: usize>(
        &self,
        acc: &gltf::Accessor,
        semantic: &str,
    ) -> Result<Vec<[f32; N]>> {
        use gltf::accessor::{DataType, Dimensions};
        let element = format!("accessors[{}]", acc.index());
        let want = match N {
            2 => Dimensions::Vec2,
            _ => Dimensions::Vec3,
        };
        if acc.dimensions() != want {
            return Err(self.err(element, format!("{semantic} must be a VEC{N} accessor")));
        }
        let norm = acc.normalized();
        let component: fn(&[u8]) -> f32 = match (acc.data_type(), norm) {
            (DataType::F32, _) => |b| f32::from_le_bytes(b[..4].try_into().unwrap()),
            (DataType::I8, true) => |b| (b[0] as i8 as f32 / 127.0).max(-1.0),
            (DataType::U8, true) => |b| b[0] as f32 / 255.0,
            (DataType::I16, true) => {
                |b| (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0)
            }
            (DataType::U16, true) => |b| u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
            (DataType::I8, false) => |b| b[0] as i8 as f32,
            (DataType::U8, false) => |b| b[0] as f32,
            (DataType::I16, false) => |b| i16::from_le_bytes([b[0], b[1]]) as f32,
            (DataType::U16, false) => |b| u16::from_le_bytes([b[0], b[1]]) as f32,
            (dt, _) => {
                return Err(self.err(
                    element,
                    format!("{semantic} cannot be {dt:?} (float, or KHR_mesh_quantization's 8/16-bit integers)"),
                ))
            }
        };
        let size = acc.data_type().size();
        let data = self.accessor_data(acc)?;
        let values: Vec<[f32; N]> = data
            .chunks_exact(acc.size())
            .map(|e| std::array::from_fn(|c| component(&e[c * size..])))
            .collect();
        if let Some(bad) = values.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(self.err(element, format!("{semantic} {bad} is not finite")));
        }
        Ok(values)
    }

    fn read_indices(
        &self,
        acc: &gltf::Accessor,
        vertex_count: usize,
        element: &str,
    ) -> Result<Vec<u32>> {
        use gltf::accessor::DataType;
        let dt = acc.data_type();
        let data = self.accessor_data(acc)?;
        let bytes = data.chunks_exact(acc.size().max(1));
        let idx: Vec<u32> = match dt {
            DataType::U8 => bytes.map(|b| b[0] as u32).collect(),
            DataType::U16 => bytes
                .map(|b| u16::from_le_bytes([b[0], b[1]]) as u32)
                .collect(),
            DataType::U32 => bytes
                .map(|b| u32::from_le_bytes(b[0..4].try_into().unwrap()))
                .collect(),
            _ => {
                return Err(self.err(
                    format!("accessors[{}]", acc.index()),
                    "indices must be unsigned integers",
                ))
            }
        };
        if let Some((k, &i)) = idx
            .iter()
            .enumerate()
            .find(|(_, &i)| i as usize >= vertex_count)
        {
            return Err(self.err(
                format!("{element}.indices"),
                format!("index {i} at position {k} is out of range ({vertex_count} vertices)"),
            ));
        }
        Ok(idx)
    }

    /// The elements of an accessor packed tightly (`count × size` bytes), after checking that
    /// every range read lies inside its buffer view and buffer: borrowed from the buffer when
    /// the view is not interleaved, else copied; for a sparse accessor (glTF 2.0 §3.6.2.3) its
    /// base (the bufferView, or zeros without one) with the sparse values written over it.
    fn accessor_data<'b>(&'b self, acc: &gltf::Accessor) -> Result<Cow<'b, [u8]>> {
        let element = format!("accessors[{}]", acc.index());
        let (count, elem) = (acc.count(), acc.size());
        let mut data = match acc.view() {
            Some(view) => {
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(self.err(
                        &element,
                        format!("byteStride {stride} is smaller than the element ({elem} bytes)"),
                    ));
                }
                let bytes = self.view_range(&view, acc.offset(), count, stride, elem, &element)?;
                if stride == elem {
                    Cow::Borrowed(bytes)
                } else {
                    Cow::Owned(
                        (0..count)
                            .flat_map(|i| &bytes[i * stride..i * stride + elem])
                            .copied()
                            .collect(),
                    )
                }
            }
            None if acc.sparse().is_some() => {
                let bytes = count
                    .checked_mul(elem)
                    .filter(|&n| n <= MAX_DECLARED_BYTES)
                    .ok_or_else(|| {
                        self.err(
                            &element,
                            format!("{count} elements without a bufferView exceed the {MAX_DECLARED_BYTES}-byte limit"),
                        )
                    })?;
                Cow::Owned(vec![0u8; bytes])
            }
            None => return Err(self.err(&element, "has no bufferView")),
        };
        let Some(sparse) = acc.sparse() else {
            return Ok(data);
        };
        let element = format!("{element}.sparse");
        let n = sparse.count();
        if n > count {
            return Err(self.err(
                &element,
                format!("count {n} is larger than the accessor's {count} elements"),
            ));
        }
        let ix = sparse.indices();
        let isize = match ix.index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        let ix_bytes = self.view_range(
            &ix.view(),
            ix.offset(),
            n,
            isize,
            isize,
            &format!("{element}.indices"),
        )?;
        let values = sparse.values();
        let val_bytes = self.view_range(
            &values.view(),
            values.offset(),
            n,
            elem,
            elem,
            &format!("{element}.values"),
        )?;
        let out = data.to_mut();
        let mut previous: Option<usize> = None;
        for k in 0..n {
            let b = &ix_bytes[k * isize..(k + 1) * isize];
            let i = match isize {
                1 => b[0] as usize,
                2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                _ => u32::from_le_bytes(b.try_into().unwrap()) as usize,
            };
            if i >= count {
                return Err(self.err(
                    format!("{element}.indices"),
                    format!("index {i} at position {k} is out of range ({count} elements)"),
                ));
            }
            if previous.is_some_and(|p| i <= p) {
                return Err(self.err(
                    format!("{element}.indices"),
                    format!("index {i} at position {k} is not greater than the one before (they must increase)"),
                ));
            }
            previous = Some(i);
            out[i * elem..(i + 1) * elem].copy_from_slice(&val_bytes[k * elem..(k + 1) * elem]);
        }
        Ok(data)
    }

    /// The bytes of `count` elements of `elem` bytes, `stride` apart, from `offset` in `view`
    /// (from the first element's start to the last one's end), checked against the view and
    /// its buffer.
    fn view_range<'b>(
        &'b self,
        view: &gltf::buffer::View,
        offset: usize,
        count: usize,
        stride: usize,
        elem: usize,
        element: &str,
    ) -> Result<&'b [u8]> {
        let buffer = &self.buffers[view.buffer().index()];
        let view_end = view
            .offset()
            .checked_add(view.length())
            .filter(|&e| e <= buffer.len())
            .ok_or_else(|| {
                self.err(
                    format!("bufferViews[{}]", view.index()),
                    format!(
                        "extends past the end of buffers[{}] ({} bytes)",
                        view.buffer().index(),
                        buffer.len()
                    ),
                )
            })?;
        let start = view.offset().checked_add(offset);
        let end = match (start, count) {
            (None, _) => None,
            (Some(s), 0) => Some(s),
            (Some(s), _) => (count - 1)
                .checked_mul(stride)
                .and_then(|k| k.checked_add(s))
                .and_then(|k| k.checked_add(elem)),
        };
        let start = start.unwrap_or(usize::MAX);
        match end {
            Some(end) if end <= view_end => Ok(&buffer[start.min(end)..end]),
            _ => Err(self.err(
                element,
                format!(
                    "{count} elements do not fit in bufferViews[{}]",
                    view.index()
                ),
            )),
        }
    }
}

/// Triangle vertex indices for a triangle list, strip or fan.
fn assemble(mode: gltf::mesh::Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    use gltf::mesh::Mode;
    match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleStrip => (0..idx.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i], idx[i + 1], idx[i + 2]]
                } else {
                    [idx[i + 1], idx[i], idx[i + 2]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..idx.len().saturating_sub(1))
            .map(|i| [idx[i], idx[i + 1], idx[0]])
            .collect(),
        _ => vec![],
    }
}
