//! OBJ/MTL loading through `tobj`, with errors that name the file and line. Geometry checks
//! tobj does not make (non-finite coordinates, degenerate triangles) happen in the scene
//! loader, once all key shapes of a mesh are known.

use super::error::SceneError;
use glam::{Vec2, Vec3};
use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// One material group of an OBJ file, triangulated.
#[derive(Clone, Debug)]
pub struct ObjGroup {
    /// Group (object) name.
    pub name: String,
    /// Positions, one per vertex.
    pub positions: Vec<Vec3>,
    /// Per-vertex normals, if every vertex has one.
    pub normals: Option<Vec<Vec3>>,
    /// Per-vertex texture coordinates (`vt`, or PLY `u v` / `s t` /
    /// `texture_u texture_v`), if every vertex has them.
    pub uvs: Option<Vec<Vec2>>,
    /// Triangles.
    pub indices: Vec<[u32; 3]>,
    /// Index into [`ObjFile::materials`], if the group uses one.
    pub material: Option<usize>,
}

/// A loaded OBJ file.
#[derive(Clone, Debug)]
pub struct ObjFile {
    /// The groups, in file order.
    pub groups: Vec<ObjGroup>,
    /// The MTL materials.
    pub materials: Vec<tobj::Material>,
    /// The texture statements of each MTL material, by material name.
    pub maps: HashMap<String, Vec<MtlMap>>,
    /// Problems that did not stop loading (one line each).
    pub warnings: Vec<String>,
    /// The material libraries read (for the scene's content hash).
    pub mtl_files: Vec<PathBuf>,
}

/// What an MTL texture statement sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MtlMapKind {
    /// `map_Kd`: the diffuse colour.
    Diffuse,
    /// `map_Ks`: the specular colour.
    Specular,
    /// `map_Ns` or `map_Pr`: the roughness (read as GGX alpha in [0, 1]).
    Roughness,
    /// `map_d`: the alpha cut-out.
    Alpha,
    /// `map_bump` or `bump`: a height map (`-bm` scales it).
    Bump,
    /// `norm`: a tangent-space normal map.
    Normal,
}

/// One texture statement of an MTL material, with where it is.
#[derive(Clone, Debug, PartialEq)]
pub struct MtlMap {
    /// What it sets.
    pub kind: MtlMapKind,
    /// The statement's keyword as written (`map_Kd`, `bump`, ...).
    pub keyword: String,
    /// The image path as written (relative to the MTL file).
    pub file: String,
    /// `-bm`: the bump multiplier.
    pub bump_scale: Option<f32>,
    /// `-clamp on`.
    pub clamp: bool,
    /// `-imfchan`: the channel a scalar map reads (`r`, `g`, `b`; `m` and `l` read r).
    pub channel: Option<crate::texture::Channel>,
    /// The MTL file.
    pub mtl: PathBuf,
    /// 1-based line and column of the image path.
    pub line: usize,
    /// See `line`.
    pub col: usize,
}

/// The texture statements of an MTL file, by material. Options (`-bm`, `-clamp`,
/// `-imfchan`; others are skipped with their arguments) come before the file name.
pub fn mtl_maps(mtl: &Path, text: &str) -> HashMap<String, Vec<MtlMap>> {
    use crate::texture::Channel;
    let mut maps: HashMap<String, Vec<MtlMap>> = HashMap::new();
    let mut current: Option<String> = None;
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let mut words = trimmed.split_whitespace();
        let Some(key) = words.next() else { continue };
        if key == "newmtl" {
            current = Some(trimmed[key.len()..].trim().to_string());
            continue;
        }
        let kind = match key {
            "map_Kd" => MtlMapKind::Diffuse,
            "map_Ks" => MtlMapKind::Specular,
            "map_Ns" | "map_ns" | "map_NS" | "map_Pr" => MtlMapKind::Roughness,
            "map_d" => MtlMapKind::Alpha,
            "map_bump" | "map_Bump" | "bump" => MtlMapKind::Bump,
            "norm" => MtlMapKind::Normal,
            _ => continue,
        };
        let Some(material) = &current else { continue };
        // Walk the options by byte offset, so the file name's column is known.
        let mut rest = &trimmed[key.len()..];
        let (mut bump_scale, mut clamp, mut channel) = (None, false, None);
        loop {
            let r = rest.trim_start();
            if !r.starts_with('-') || r.len() < 2 || r.as_bytes()[1].is_ascii_digit() {
                rest = r;
                break;
            }
            let opt_end = r.find(char::is_whitespace).unwrap_or(r.len());
            let opt = &r[..opt_end];
            let mut after = &r[opt_end..];
            let mut take = || {
                let a = after.trim_start();
                let end = a.find(char::is_whitespace).unwrap_or(a.len());
                after = &a[end..];
                &a[..end]
            };
            match opt {
                "-bm" => bump_scale = take().parse().ok(),
                "-clamp" => clamp = take() == "on",
                "-imfchan" => {
                    channel = match take() {
                        "g" => Some(Channel::G),
                        "b" => Some(Channel::B),
                        _ => Some(Channel::R),
                    }
                }
                "-blendu" | "-blendv" | "-cc" | "-type" | "-texres" | "-boost" => {
                    take();
                }
                "-mm" => {
                    take();
                    take();
                }
                // -o, -s, -t and unknown options: up to three numbers.
                _ => {
                    for _ in 0..3 {
                        let a = after.trim_start();
                        let end = a.find(char::is_whitespace).unwrap_or(a.len());
                        if a[..end].parse::<f32>().is_err() {
                            break;
                        }
                        after = &a[end..];
                    }
                }
            }
            rest = after;
        }
        let file = rest.trim();
        if file.is_empty() {
            continue;
        }
        let offset = line.len() - rest.len();
        maps.entry(material.clone()).or_default().push(MtlMap {
            kind,
            keyword: key.to_string(),
            file: file.to_string(),
            bump_scale,
            clamp,
            channel,
            mtl: mtl.to_path_buf(),
            line: i + 1,
            col: line[..offset].chars().count() + 1,
        });
    }
    maps
}

/// Counts the lines tobj has consumed, so its errors can name a line: `lines` complete
/// lines, and whether a partial one has been started after them.
struct LineCounter<R> {
    inner: R,
    lines: Rc<Cell<(usize, bool)>>,
}

impl<R: Read> Read for LineCounter<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.inner.read(buf)
    }
}

impl<R: BufRead> BufRead for LineCounter<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        self.inner.fill_buf()
    }
    fn consume(&mut self, amt: usize) {
        if let Ok(buf) = self.inner.fill_buf() {
            let used = &buf[..amt.min(buf.len())];
            if !used.is_empty() {
                let n = used.iter().filter(|&&b| b == b'\n').count();
                let (lines, _) = self.lines.get();
                self.lines.set((lines + n, used.last() != Some(&b'\n')));
            }
        }
        self.inner.consume(amt)
    }
}

fn describe(e: &tobj::LoadError) -> &'static str {
    use tobj::LoadError as E;
    match e {
        E::PositionParseError => "expected a vertex position `v x y z` with finite numbers",
        E::NormalParseError => "expected a normal `vn x y z`",
        E::TexcoordParseError => "expected a texture coordinate `vt u [v]`",
        E::FaceParseError => "expected a face `f i j k ...` of vertex indices",
        E::InvalidPolygon => "a face needs at least 3 vertices",
        E::FaceVertexOutOfBounds => "face vertex index out of range (or 0)",
        E::FaceTexCoordOutOfBounds => "face texture coordinate index out of range",
        E::FaceNormalOutOfBounds => "face normal index out of range",
        E::ColorParseError => "expected three numbers",
        E::MaterialParseError => "malformed material statement",
        E::InvalidObjectName => "invalid object name",
        E::UnrecognizedCharacter => "unrecognised character",
        _ => "malformed OBJ",
    }
}

/// What tobj does not check: faces with fewer than 3 vertices (it drops them silently).
/// Also finds the `mtllib` line, for errors about the material library.
fn prescan(path: &Path, text: &[u8]) -> Result<Option<usize>, SceneError> {
    // On bytes, not strings: this pass reads every line of files of millions of faces.
    let mut mtllib = None;
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        let mut words = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        match words.next() {
            Some(b"f") if words.count() < 3 => {
                return Err(SceneError::at_line(
                    path,
                    i + 1,
                    1,
                    "a face needs at least 3 vertices",
                ));
            }
            Some(b"mtllib") if mtllib.is_none() => mtllib = Some(i + 1),
            _ => {}
        }
    }
    Ok(mtllib)
}

/// One tobj model as a group of triangles.
fn group(model: tobj::Model) -> ObjGroup {
    let mesh = model.mesh;
    let to_vec3 = |v: &[f32]| -> Vec<Vec3> {
        v.chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect()
    };
    ObjGroup {
        name: model.name,
        positions: to_vec3(&mesh.positions),
        normals: (mesh.normals.len() == mesh.positions.len() && !mesh.normals.is_empty())
            .then(|| to_vec3(&mesh.normals)),
        uvs: (mesh.texcoords.len() * 3 == mesh.positions.len() * 2 && !mesh.texcoords.is_empty())
            .then(|| {
                mesh.texcoords
                    .chunks_exact(2)
                    .map(|c| Vec2::new(c[0], c[1]))
                    .collect()
            }),
        indices: mesh
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
        material: mesh.material_id,
    }
}

/// Loads `path`; MTL files are resolved relative to it.
pub fn load(path: &Path) -> Result<ObjFile, SceneError> {
    let text = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // The prescan runs beside tobj's parse (on another core when there is one): both only
    // read `text`, and the prescan's error, if any, is reported first as before.
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let (mtllib_line, loaded, lines, mtl_error, mtl_texts) = std::thread::scope(|scope| {
        let pre = scope.spawn(|| prescan(path, &text));
        let lines = Rc::new(Cell::new((0, false)));
        let mut reader = LineCounter {
            inner: BufReader::new(&text[..]),
            lines: lines.clone(),
        };
        let mtl_error: Rc<Cell<Option<(PathBuf, String)>>> = Rc::new(Cell::new(None));
        let mtl_err = mtl_error.clone();
        let mtl_texts: Rc<RefCell<Vec<(PathBuf, String)>>> = Rc::default();
        let texts = mtl_texts.clone();
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ignore_points: true,
            ignore_lines: true,
        };
        let loaded = tobj::load_obj_buf(&mut reader, &opts, |mtl: &Path| {
            let full = dir.join(mtl);
            match std::fs::read(&full) {
                Ok(bytes) => {
                    let loaded =
                        tobj::load_mtl_buf(&mut BufReader::new(&bytes[..])).inspect_err(|e| {
                            mtl_err.set(Some((full.clone(), e.to_string())));
                        });
                    let text = String::from_utf8_lossy(&bytes).into_owned();
                    texts.borrow_mut().push((full.clone(), text));
                    loaded
                }
                Err(e) => {
                    mtl_err.set(Some((full.clone(), e.to_string())));
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        });
        let pre = pre.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        let texts = mtl_texts.take();
        (pre, loaded, lines, mtl_error, texts)
    });
    let mtllib_line = mtllib_line?;
    let (models, materials) = loaded.map_err(|e| {
        // The failing line is the last one tobj read (complete, or started).
        let (complete, partial) = lines.get();
        SceneError::at_line(
            path,
            (complete + usize::from(partial)).max(1),
            1,
            describe(&e),
        )
    })?;
    if let Some((mtl, why)) = mtl_error.take() {
        let message = format!("material library {}: {why}", mtl.display());
        return Err(match mtllib_line {
            Some(line) => SceneError::at_line(path, line, 1, message),
            None => SceneError::invalid(path, message),
        });
    }
    let materials = materials.map_err(|e| SceneError::invalid(path, format!("materials: {e}")))?;

    let mut maps = HashMap::new();
    for (mtl, text) in &mtl_texts {
        maps.extend(mtl_maps(mtl, text));
    }
    let mtl_files = mtl_texts.into_iter().map(|(mtl, _)| mtl).collect();
    let groups = models.into_iter().map(group).collect();
    Ok(ObjFile {
        groups,
        materials,
        maps,
        warnings: Vec::new(),
        mtl_files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mtl_maps_are_found_with_options_and_columns() {
        let text = "newmtl leaf\n\tmap_Kd textures/leaf.png\n  map_d -clamp on tex/mask.png\nbump -bm 0.5 -o 1 2 h.png\nmap_Ka ignored.png\nnewmtl b\nnorm -imfchan g n.png\n";
        let maps = mtl_maps(Path::new("a.mtl"), text);
        let leaf = &maps["leaf"];
        assert_eq!(leaf.len(), 3);
        assert_eq!(
            (leaf[0].kind, leaf[0].file.as_str()),
            (MtlMapKind::Diffuse, "textures/leaf.png")
        );
        assert_eq!((leaf[0].line, leaf[0].col), (2, 9));
        assert_eq!(
            (leaf[1].kind, leaf[1].clamp, leaf[1].file.as_str()),
            (MtlMapKind::Alpha, true, "tex/mask.png")
        );
        assert_eq!((leaf[1].line, leaf[1].col), (3, 19));
        assert_eq!(
            (leaf[2].kind, leaf[2].bump_scale, leaf[2].file.as_str()),
            (MtlMapKind::Bump, Some(0.5), "h.png")
        );
        let b = &maps["b"];
        assert_eq!(
            (b[0].kind, b[0].channel),
            (MtlMapKind::Normal, Some(crate::texture::Channel::G))
        );
    }
}
