//! `ember export`: the loaded scene as other renderers can read it, for side-by-side
//! comparisons (`scripts/compare-mitsuba.py`): every mesh in world space exactly as Ember
//! renders it (after MTL mapping, transforms, winding fixes and cleaning) as binary PLY,
//! and a JSON manifest of its material (Ember's parameters), emission and the environment.
//! The camera is not exported: it stays in the scene file's own terms.

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use renderer::bsdf::Bsdf;
use renderer::material::Material;
use renderer::scene::Scene;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `ember export`.
#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The scene file; the built-in Cornell box when omitted
    pub scene: Option<PathBuf>,
    /// Output folder (created): manifest.json and mesh<N>.ply
    #[arg(short, long)]
    pub output: PathBuf,
    /// Leave shading normals out (renderers differ in how they reconcile shading and
    /// geometric normals; without them both shade with the geometric normal)
    #[arg(long)]
    pub face_normals: bool,
}

/// A material in Ember's own parameters (see `renderer::bsdf`).
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum MaterialOut {
    Diffuse {
        reflectance: [f32; 3],
    },
    Mirror {
        reflectance: [f32; 3],
    },
    /// GGX with Schlick's Fresnel.
    Conductor {
        f0: [f32; 3],
        alpha: f32,
    },
    /// Lambertian plus GGX (Schlick), lobes added.
    Glossy {
        diffuse: [f32; 3],
        f0: [f32; 3],
        alpha: f32,
    },
    Dielectric {
        eta: f32,
    },
}

#[derive(Serialize)]
struct MeshOut {
    file: String,
    name: String,
    triangles: usize,
    material: MaterialOut,
    /// Emitted radiance, if the mesh is an area light.
    emission: Option<[f32; 3]>,
    two_sided: bool,
    /// Whether the mesh carries shading normals (per-vertex `nx ny nz` in the PLY).
    normals: bool,
}

#[derive(Serialize)]
struct Manifest {
    meshes: Vec<MeshOut>,
    /// A constant environment's radiance.
    environment: Option<[f32; 3]>,
    /// An environment map (Ember's lat-long convention, which is Mitsuba 3's).
    environment_map: Option<EnvMapOut>,
}

#[derive(Serialize)]
struct EnvMapOut {
    /// The image, absolute.
    file: String,
    /// Degrees about +y, right-handed.
    rotate: f32,
    scale: f32,
}

fn material(m: &Material) -> Result<MaterialOut> {
    let b = m.constant_bsdf().ok_or_else(|| {
        UsageError("export writes materials with constant parameters only".into())
    })?;
    Ok(match b {
        Bsdf::Diffuse(d) => MaterialOut::Diffuse {
            reflectance: d.reflectance.into(),
        },
        Bsdf::Mirror(r) => MaterialOut::Mirror {
            reflectance: r.into(),
        },
        Bsdf::Conductor(c) => MaterialOut::Conductor {
            f0: c.f0.into(),
            alpha: c.alpha,
        },
        Bsdf::Glossy(g) => MaterialOut::Glossy {
            diffuse: g.diffuse.reflectance.into(),
            f0: g.specular.f0.into(),
            alpha: g.specular.alpha,
        },
        Bsdf::Dielectric(d) => MaterialOut::Dielectric { eta: d.eta },
    })
}

/// Writes one binary little-endian PLY.
fn write_ply(
    path: &Path,
    positions: &[glam::Vec3],
    normals: Option<&[glam::Vec3]>,
    indices: &[[u32; 3]],
) -> Result<()> {
    let mut out = Vec::with_capacity(positions.len() * 24 + indices.len() * 13 + 256);
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment written by ember export\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        positions.len()
    )?;
    if normals.is_some() {
        out.extend_from_slice(b"property float nx\nproperty float ny\nproperty float nz\n");
    }
    write!(
        out,
        "element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        indices.len()
    )?;
    for (i, p) in positions.iter().enumerate() {
        for c in p.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(n) = normals {
            for c in n[i].to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    for t in indices {
        out.push(3);
        for i in t {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
}

/// Writes `scene` into `dir`; returns the number of meshes written (meshes without
/// triangles are left out).
pub fn export(scene: &Scene, dir: &Path, face_normals: bool) -> Result<usize> {
    if scene.has_motion() {
        return Err(UsageError(
            "export writes static scenes only (this one has motion blur)".into(),
        )
        .into());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut meshes = Vec::new();
    for (i, (mesh, shading)) in scene.geometry.meshes.iter().zip(&scene.shading).enumerate() {
        if mesh.indices.is_empty() {
            continue;
        }
        let file = format!("mesh{i}.ply");
        let normals = (!face_normals)
            .then_some(shading.normals.as_ref())
            .flatten()
            .map(|n| n[0].as_slice());
        write_ply(&dir.join(&file), &mesh.keys[0], normals, &mesh.indices)?;
        meshes.push(MeshOut {
            file,
            name: shading.name.clone(),
            triangles: mesh.indices.len(),
            material: material(&scene.materials[shading.material as usize])?,
            emission: shading.emission.map(Into::into),
            two_sided: shading.two_sided,
            normals: normals.is_some(),
        });
    }
    let written = meshes.len();
    let manifest = Manifest {
        meshes,
        environment: scene
            .lights
            .environment()
            .and_then(|e| e.constant_radiance())
            .map(Into::into),
        environment_map: match scene.lights.environment().and_then(|e| e.map()) {
            Some(m) => {
                let src = m.source();
                let file = std::fs::canonicalize(&src.path)
                    .with_context(|| format!("resolving {}", src.path.display()))?;
                Some(EnvMapOut {
                    file: file.display().to_string(),
                    rotate: src.rotate_degrees,
                    scale: src.scale,
                })
            }
            None => None,
        },
    };
    let path = dir.join("manifest.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(written)
}

/// Runs `ember export`.
pub fn run(a: ExportArgs) -> Result<()> {
    let scene = crate::render::load_scene_arg(&a.scene, None)?;
    let written = export(&scene, &a.output, a.face_normals)?;
    eprintln!(
        "wrote {} ({written} meshes)",
        a.output.join("manifest.json").display()
    );
    Ok(())
}
