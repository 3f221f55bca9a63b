//! OBJ/MTL loading through `tobj`, with errors that name the file and line. Geometry checks
//! tobj does not make (non-finite coordinates, degenerate triangles) happen in the scene
//! loader, once all key shapes of a mesh are known.

use super::error::SceneError;
use glam::{Vec2, Vec3};
use std::cell::Cell;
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
    /// Problems that did not stop loading (one line each).
    pub warnings: Vec<String>,
    /// The material libraries read (for the scene's content hash).
    pub mtl_files: Vec<PathBuf>,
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

/// A warning for every texture map the materials name (textures are not read yet).
fn texture_warnings(materials: &[tobj::Material], dir: &Path) -> Vec<String> {
    let mut warnings = Vec::new();
    for m in materials {
        for (what, tex) in [
            ("map_Kd", &m.diffuse_texture),
            ("map_Ks", &m.specular_texture),
            ("map_Bump", &m.normal_texture),
        ] {
            if let Some(t) = tex {
                let exists = dir.join(t).is_file();
                warnings.push(format!(
                    "material `{}`: {what} `{t}`{}; textures are not supported, using the constant colour",
                    m.name,
                    if exists { "" } else { " is missing" }
                ));
            }
        }
    }

    warnings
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
    let (mtllib_line, loaded, lines, mtl_error, mtl_files) = std::thread::scope(|scope| {
        let pre = scope.spawn(|| prescan(path, &text));
        let lines = Rc::new(Cell::new((0, false)));
        let mut reader = LineCounter {
            inner: BufReader::new(&text[..]),
            lines: lines.clone(),
        };
        let mtl_error: Rc<Cell<Option<(PathBuf, String)>>> = Rc::new(Cell::new(None));
        let mtl_err = mtl_error.clone();
        let mtl_read: Rc<std::cell::RefCell<Vec<PathBuf>>> = Rc::default();
        let mtl_seen = mtl_read.clone();
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ignore_points: true,
            ignore_lines: true,
        };
        let loaded = tobj::load_obj_buf(&mut reader, &opts, |mtl: &Path| {
            let full = dir.join(mtl);
            match std::fs::File::open(&full) {
                Ok(f) => tobj::load_mtl_buf(&mut BufReader::new(f))
                    .inspect(|_| mtl_seen.borrow_mut().push(full.clone()))
                    .inspect_err(|e| {
                        mtl_err.set(Some((full.clone(), e.to_string())));
                    }),
                Err(e) => {
                    mtl_err.set(Some((full.clone(), e.to_string())));
                    Err(tobj::LoadError::OpenFileFailed)
                }
            }
        });
        let pre = pre.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        (pre, loaded, lines, mtl_error, mtl_read.take())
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

    let warnings = texture_warnings(&materials, &dir);
    let groups = models.into_iter().map(group).collect();
    Ok(ObjFile {
        groups,
        materials,
        warnings,
        mtl_files,
    })
}
