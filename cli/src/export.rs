//! `ember export`: the loaded scene as other renderers can read it, for side-by-side
//! comparisons (`scripts/compare-mitsuba.py`): every mesh in world space exactly as Ember
//! renders it (after MTL mapping, transforms, winding fixes and cleaning) as binary PLY
//! (with its shading normals and texture coordinates), and a JSON manifest of its material
//! (Ember's parameters: constants, or image textures named by file, channel, sRGB, scale
//! and wrap mode), its alpha cut-out and normal or bump map, emission and the environment.
//! The camera is not exported: it stays in the scene file's own terms.

use crate::UsageError;
use anyhow::{Context, Result};
use clap::Args;
use renderer::bsdf::Bsdf;
use renderer::material::{Material, NormalMap, SurfaceMaps};
use renderer::math::Rgb;
use renderer::scene::Scene;
use renderer::texture::{Param, TextureParam};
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

/// A material parameter: a constant (written as today: a number or an `[r, g, b]` array)
/// or an image texture.
#[derive(Serialize)]
#[serde(untagged)]
enum ParamOut<T> {
    Constant(T),
    Texture(TextureOut),
}

/// An image texture as Ember reads it (see `renderer::texture`): texture coordinates with
/// `(0, 0)` at the image's bottom-left corner (v runs up the image), bilinear filtering
/// between texel centres at half-integers, the value `clamp(lookup · scale, 0, max)`.
#[derive(Serialize)]
struct TextureOut {
    /// The image file, absolute.
    file: String,
    /// The channel a scalar parameter reads (`r`, `g`, `b` or `a`; a grey image repeats
    /// its value in r, g and b, and a missing alpha reads 1). Absent for colours.
    #[serde(skip_serializing_if = "Option::is_none")]
    channel: Option<&'static str>,
    /// Whether the colour channels are sRGB-decoded to linear (false: read as linear
    /// data; always false for HDR and EXR images, which are linear).
    srgb: bool,
    /// Multiplies the filtered value (a bump map's height in scene units).
    scale: f32,
    /// `repeat` or `clamp`, outside `[0, 1]²`.
    wrap: &'static str,
    /// The value is clamped to `[0, max]` after scaling; absent: no upper bound.
    #[serde(skip_serializing_if = "Option::is_none")]
    max: Option<f32>,
    /// Normal maps only: which way green points, `opengl` (towards +v) or `directx` (−v).
    #[serde(skip_serializing_if = "Option::is_none")]
    convention: Option<&'static str>,
}

/// A material in Ember's own parameters (see `renderer::bsdf`).
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum MaterialOut {
    Diffuse {
        reflectance: ParamOut<[f32; 3]>,
    },
    Mirror {
        reflectance: ParamOut<[f32; 3]>,
    },
    /// GGX with Schlick's Fresnel.
    Conductor {
        f0: ParamOut<[f32; 3]>,
        alpha: ParamOut<f32>,
    },
    /// Lambertian plus GGX (Schlick), lobes added.
    Glossy {
        diffuse: ParamOut<[f32; 3]>,
        f0: ParamOut<[f32; 3]>,
        alpha: ParamOut<f32>,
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
    /// Whether the mesh carries texture coordinates (per-vertex `u v` in the PLY, Ember's
    /// convention: v runs up the image). Without them Ember's texture coordinates are the
    /// barycentrics (b1 + b2, b2) of each triangle.
    uvs: bool,
    /// The alpha cut-out (coverage in [0, 1], stochastic in Ember), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    alpha: Option<ParamOut<f32>>,
    /// A tangent-space normal map (rgb → `2·rgb − 1` in the frame tangent along ∂p/∂u,
    /// bitangent towards ∂p/∂v, normal; green towards +v, or −v when its `convention` is
    /// `directx`), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    normal_map: Option<TextureOut>,
    /// A bump (height) map: `channel · scale` is a displacement along the normal in scene
    /// units, its gradient taken by central differences one texel apart; if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    bump_map: Option<TextureOut>,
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

/// A texture parameter; `scalar`: it reads one channel.
fn texture(t: &TextureParam, scalar: bool) -> Result<TextureOut> {
    let file = t.texture.path().ok_or_else(|| {
        UsageError("export: a texture was not read from a file (built in memory)".into())
    })?;
    Ok(TextureOut {
        file: file.display().to_string(),
        channel: scalar.then_some(t.channel.name()),
        srgb: t.srgb && !t.texture.is_linear(),
        scale: t.scale,
        wrap: t.wrap.name(),
        max: t.max.is_finite().then_some(t.max),
        convention: None,
    })
}

fn colour(p: &Param<Rgb>) -> Result<ParamOut<[f32; 3]>> {
    Ok(match p {
        Param::Constant(c) => ParamOut::Constant((*c).into()),
        Param::Texture(t) => ParamOut::Texture(texture(t, false)?),
    })
}

fn scalar(p: &Param<f32>) -> Result<ParamOut<f32>> {
    Ok(match p {
        Param::Constant(c) => ParamOut::Constant(*c),
        Param::Texture(t) => ParamOut::Texture(texture(t, true)?),
    })
}

/// The material of mesh `name`: its constant BSDF when every parameter is constant (as
/// Ember evaluates it, e.g. a conductor of α below 10⁻³ is a mirror), else its parameters
/// with their textures.
fn material(m: &Material, name: &str) -> Result<MaterialOut> {
    let Some(b) = m.constant_bsdf() else {
        return Ok(match m {
            Material::Diffuse(d) => MaterialOut::Diffuse {
                reflectance: colour(&d.reflectance)?,
            },
            Material::Mirror(r) => MaterialOut::Mirror {
                reflectance: colour(&r.reflectance)?,
            },
            Material::Conductor(c) => MaterialOut::Conductor {
                f0: colour(&c.f0)?,
                alpha: scalar(&c.alpha)?,
            },
            Material::Glossy(g) => MaterialOut::Glossy {
                diffuse: colour(&g.diffuse)?,
                f0: colour(&g.specular)?,
                alpha: scalar(&g.alpha)?,
            },
            // Neither Mitsuba's nor pbrt's smooth dielectric takes a varying index.
            Material::Dielectric(_) => {
                return Err(UsageError(format!(
                    "export: mesh `{name}`: a textured `eta` (index of refraction) cannot be \
                     exported; other renderers take a constant index"
                ))
                .into())
            }
        });
    };
    let c = ParamOut::Constant;
    Ok(match b {
        Bsdf::Diffuse(d) => MaterialOut::Diffuse {
            reflectance: c(d.reflectance.into()),
        },
        Bsdf::Mirror(r) => MaterialOut::Mirror {
            reflectance: c(r.into()),
        },
        Bsdf::Conductor(k) => MaterialOut::Conductor {
            f0: c(k.f0.into()),
            alpha: ParamOut::Constant(k.alpha),
        },
        Bsdf::Glossy(g) => MaterialOut::Glossy {
            diffuse: c(g.diffuse.reflectance.into()),
            f0: c(g.specular.f0.into()),
            alpha: ParamOut::Constant(g.specular.alpha),
        },
        Bsdf::Dielectric(d) => MaterialOut::Dielectric { eta: d.eta },
    })
}

/// Writes one binary little-endian PLY: positions, then `nx ny nz` and `u v` per vertex
/// when given.
fn write_ply(
    path: &Path,
    positions: &[glam::Vec3],
    normals: Option<&[glam::Vec3]>,
    uvs: Option<&[glam::Vec2]>,
    indices: &[[u32; 3]],
) -> Result<()> {
    let mut out = Vec::with_capacity(positions.len() * 32 + indices.len() * 13 + 256);
    write!(
        out,
        "ply\nformat binary_little_endian 1.0\ncomment written by ember export\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        positions.len()
    )?;
    if normals.is_some() {
        out.extend_from_slice(b"property float nx\nproperty float ny\nproperty float nz\n");
    }
    if uvs.is_some() {
        out.extend_from_slice(b"property float u\nproperty float v\n");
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
        if let Some(t) = uvs {
            for c in t[i].to_array() {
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
        let uvs = shading.uvs.as_deref();
        write_ply(&dir.join(&file), &mesh.keys[0], normals, uvs, &mesh.indices)?;
        let maps: &SurfaceMaps = &scene.surface_maps[shading.material as usize];
        let (normal_map, bump_map) = match &maps.normal {
            Some(NormalMap::Tangent(t, convention)) => (
                Some(TextureOut {
                    convention: Some(convention.name()),
                    ..texture(t, false)?
                }),
                None,
            ),
            Some(NormalMap::Bump(t)) => (None, Some(texture(t, true)?)),
            None => (None, None),
        };
        meshes.push(MeshOut {
            file,
            name: shading.name.clone(),
            triangles: mesh.indices.len(),
            material: material(&scene.materials[shading.material as usize], &shading.name)?,
            emission: shading.emission.map(Into::into),
            two_sided: shading.two_sided,
            normals: normals.is_some(),
            uvs: uvs.is_some(),
            alpha: maps.alpha.as_ref().map(scalar).transpose()?,
            normal_map,
            bump_map,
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
