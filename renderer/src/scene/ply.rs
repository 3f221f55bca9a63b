//! PLY loading through `ply-rs-bw` (ASCII and binary, either byte order): the format
//! pbrt-v4 and Mitsuba recommend for large meshes, since a binary file is read without
//! parsing text (the 1.4M-triangle armadillo loads in a small fraction of its OBJ time).
//!
//! Read: `vertex` elements with `x y z` (float or double), optional `nx ny nz`, optional
//! texture coordinates (`u v`, `s t`, or `texture_u texture_v`), and
//! `face` elements with a `vertex_indices` (or `vertex_index`) list of any integer type;
//! polygons are triangulated as fans. Other elements and properties are ignored. The
//! result has the shape of an OBJ file with one group and no materials, so the scene
//! loader treats both formats alike.

use super::error::SceneError;
use super::obj::{ObjFile, ObjGroup};
use glam::{Vec2, Vec3};
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{PropertyAccess, PropertyAccessResult};
use std::io::BufReader;
use std::path::Path;

/// One `vertex` element.
struct PlyVertex {
    p: [f32; 3],
    n: [f32; 3],
    /// Which of `nx ny nz` were present (bit per component).
    has_n: u8,
    uv: [f32; 2],
    /// Which of the texture coordinates were present (bit per component).
    has_uv: u8,
}

impl PlyVertex {
    fn set(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        match name {
            "x" => self.p[0] = v,
            "y" => self.p[1] = v,
            "z" => self.p[2] = v,
            "nx" | "ny" | "nz" => {
                let i = usize::from(name.as_bytes()[1] - b'x');
                self.n[i] = v;
                self.has_n |= 1 << i;
            }
            "u" | "s" | "texture_u" | "texture_s" => {
                self.uv[0] = v;
                self.has_uv |= 1;
            }
            "v" | "t" | "texture_v" | "texture_t" => {
                self.uv[1] = v;
                self.has_uv |= 2;
            }
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        PlyVertex {
            p: [0.0; 3],
            n: [0.0; 3],
            has_n: 0,
            uv: [0.0; 2],
            has_uv: 0,
        }
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        self.set(name, v as f32)
    }
}

/// One `face` element: its vertex indices (negative ones kept as such, to be rejected).
/// Triangles, nearly every face of a large mesh, are kept inline: a heap list per face
/// would double the loader's peak memory on a million-triangle file.
struct PlyFace {
    /// The first three indices (`len` of them are valid when `len < 3`).
    tri: [i64; 3],
    /// All indices when there are more than three.
    polygon: Vec<i64>,
    len: usize,
}

impl PlyFace {
    fn set<T: Copy + Into<i64>>(&mut self, name: &str, v: Vec<T>) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        self.len = v.len();
        for (t, &i) in self.tri.iter_mut().zip(&v) {
            *t = i.into();
        }
        if v.len() > 3 {
            self.polygon = v.into_iter().map(Into::into).collect();
        }
        PropertyAccessResult::Set
    }

    fn indices(&self) -> &[i64] {
        if self.len > 3 {
            &self.polygon
        } else {
            &self.tri[..self.len]
        }
    }
}

impl PropertyAccess for PlyFace {
    fn new() -> Self {
        PlyFace {
            tri: [0; 3],
            polygon: Vec::new(),
            len: 0,
        }
    }
    fn set_list_char(&mut self, name: &str, v: Vec<i8>) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_list_uchar(&mut self, name: &str, v: Vec<u8>) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_list_short(&mut self, name: &str, v: Vec<i16>) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_list_ushort(&mut self, name: &str, v: Vec<u16>) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_list_int(&mut self, name: &str, v: Vec<i32>) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_list_uint(&mut self, name: &str, v: Vec<u32>) -> PropertyAccessResult {
        self.set(name, v)
    }
}

/// The scene error for a parser error: at its line when the parser knows one (ASCII
/// files and the header).
fn parse_error(path: &Path, e: &ParseError, expected: &str) -> SceneError {
    let text = e.to_string();
    let first = text.lines().next().unwrap_or("");
    // The parser's "Line N: " prefix is said by the location already.
    let first = match e.line() {
        Some(line) => first.trim_start_matches(&format!("Line {line}: ")),
        None => first,
    };
    let message = format!(
        "malformed PLY: {} (expected {expected})",
        first.trim_end_matches('.')
    );
    match e.line() {
        Some(line) => SceneError::at_line(path, line, 1, message),
        None => SceneError::invalid(path, message),
    }
}

const HEADER: &str = "a header of `ply`, `format`, `element` and `property` lines and `end_header`";
const PAYLOAD: &str = "each element to hold the properties its header declares";

/// The faces as triangles (fans), checking every index against `n` vertices.
fn triangulate(path: &Path, faces: &[PlyFace], n: usize) -> Result<Vec<[u32; 3]>, SceneError> {
    let mut indices = Vec::with_capacity(faces.len());
    for (f, face) in faces.iter().enumerate() {
        let face = face.indices();
        if face.len() < 3 {
            return Err(SceneError::invalid(
                path,
                format!(
                    "face {f} has {} vertex indices; a face needs at least 3",
                    face.len()
                ),
            ));
        }
        let mut idx = [0u32; 3];
        for (k, &i) in face.iter().enumerate() {
            if i < 0 || i as u64 >= n as u64 {
                return Err(SceneError::invalid(
                    path,
                    format!("face {f}: vertex index {i} out of range (the file has {n} vertices)"),
                ));
            }
            // Fan triangulation: (0, k-1, k) for every k >= 2.
            match k {
                0 => idx[0] = i as u32,
                1 => idx[2] = i as u32,
                _ => {
                    idx[1] = idx[2];
                    idx[2] = i as u32;
                    indices.push(idx);
                }
            }
        }
    }
    Ok(indices)
}

/// Loads the PLY file at `path` as one group.
pub fn load(path: &Path) -> Result<ObjFile, SceneError> {
    let file = std::fs::File::open(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = Reader::new(BufReader::with_capacity(1 << 20, file));
    let vertex_parser = Parser::<PlyVertex>::new();
    let face_parser = Parser::<PlyFace>::new();
    let header = vertex_parser
        .read_header(&mut reader)
        .map_err(|e| parse_error(path, &e, HEADER))?;
    let mut vertices = None;
    let mut faces = None;
    // Elements come in header order; unknown ones are read and dropped.
    for element in header.elements.values() {
        match element.name.as_str() {
            "vertex" => {
                vertices = Some(
                    vertex_parser
                        .read_payload_for_element(&mut reader, element, &header)
                        .map_err(|e| parse_error(path, &e, PAYLOAD))?,
                );
            }
            "face" => {
                faces = Some(
                    face_parser
                        .read_payload_for_element(&mut reader, element, &header)
                        .map_err(|e| parse_error(path, &e, PAYLOAD))?,
                );
            }
            _ => {
                Parser::<ply_rs_bw::ply::DefaultElement>::new()
                    .read_payload_for_element(&mut reader, element, &header)
                    .map_err(|e| parse_error(path, &e, PAYLOAD))?;
            }
        }
    }
    let vertices =
        vertices.ok_or_else(|| SceneError::invalid(path, "a PLY mesh needs a `vertex` element"))?;
    let faces =
        faces.ok_or_else(|| SceneError::invalid(path, "a PLY mesh needs a `face` element"))?;
    let n = vertices.len();
    let indices = triangulate(path, &faces, n)?;
    let all_normals = n > 0 && vertices.iter().all(|v| v.has_n == 0b111);
    let all_uvs = n > 0 && vertices.iter().all(|v| v.has_uv == 0b11);
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(ObjFile {
        groups: vec![ObjGroup {
            name,
            positions: vertices.iter().map(|v| Vec3::from(v.p)).collect(),
            normals: all_normals.then(|| vertices.iter().map(|v| Vec3::from(v.n)).collect()),
            uvs: all_uvs.then(|| vertices.iter().map(|v| Vec2::from(v.uv)).collect()),
            indices,
            material: None,
        }],
        materials: Vec::new(),
        maps: Default::default(),
        warnings: Vec::new(),
        mtl_files: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(bytes: &[u8]) -> tempfile::NamedTempFile {
        let f = tempfile::Builder::new().suffix(".ply").tempfile().unwrap();
        std::fs::write(f.path(), bytes).unwrap();
        f
    }

    const QUAD_ASCII: &str = "ply\nformat ascii 1.0\ncomment a unit quad\n\
        element vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        property float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n\
        0 0 0 0 0 1 255\n1 0 0 0 0 1 255\n1 1 0 0 0 1 255\n0 1 0 0 0 1 255\n4 0 1 2 3\n";

    #[test]
    fn ascii_quad_is_two_triangles_with_normals() {
        let f = write(QUAD_ASCII.as_bytes());
        let o = load(f.path()).unwrap();
        let g = &o.groups[0];
        assert_eq!(g.positions.len(), 4);
        assert_eq!(g.positions[2], Vec3::new(1.0, 1.0, 0.0));
        assert_eq!(g.indices, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(g.normals.as_ref().unwrap()[3], Vec3::Z);
    }

    #[test]
    fn binary_little_endian_doubles_and_uint_indices() {
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n\
            property double x\nproperty double y\nproperty double z\n\
            element face 1\nproperty list uchar uint vertex_index\nend_header\n"
            .to_vec();
        for p in [[0.0f64, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.5]] {
            for c in p {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.push(3);
        for i in [0u32, 1, 2] {
            b.extend_from_slice(&i.to_le_bytes());
        }
        let f = write(&b);
        let o = load(f.path()).unwrap();
        let g = &o.groups[0];
        assert_eq!(g.positions[2], Vec3::new(0.0, 3.0, 0.5));
        assert_eq!(g.indices, vec![[0, 1, 2]]);
        assert!(g.normals.is_none());
    }

    #[test]
    fn bad_files_are_errors_naming_the_problem() {
        let out_of_range = QUAD_ASCII.replace("4 0 1 2 3", "4 0 1 2 9");
        let e = load(write(out_of_range.as_bytes()).path()).unwrap_err();
        assert!(e.to_string().contains("out of range"), "{e}");
        let two = QUAD_ASCII.replace("4 0 1 2 3", "2 0 1");
        let e = load(write(two.as_bytes()).path()).unwrap_err();
        assert!(e.to_string().contains("at least 3"), "{e}");
        let garbage = QUAD_ASCII.replace("1 1 0 0 0 1 255", "1 one 0 0 0 1 255");
        let e = load(write(garbage.as_bytes()).path()).unwrap_err();
        assert!(e.to_string().contains("malformed PLY"), "{e}");
        let header = QUAD_ASCII.replace("element face 1", "element face");
        let e = load(write(header.as_bytes()).path()).unwrap_err();
        assert!(e.to_string().contains("malformed PLY"), "{e}");
        let truncated = &QUAD_ASCII.as_bytes()[..QUAD_ASCII.len() - 12];
        assert!(load(write(truncated).path()).is_err());
    }
}
