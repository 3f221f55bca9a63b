//! `ember check SCENE`: parse and validate without rendering, print a summary.

use anyhow::Result;
use clap::Args;
use renderer::light::{EnvSampling, LightChoice};
use renderer::scene::{load_scene, Scene};
use std::path::PathBuf;

/// Arguments of `ember check`.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
}

/// Prints what a scene holds (used by `check` and at the start of `render`).
pub fn summary(scene: &Scene) -> String {
    let g = &scene.geometry;
    let s = &scene.settings;
    let moving_meshes = g.meshes.iter().filter(|m| m.is_deforming()).count();
    let mut out = format!(
        "meshes: {} ({} triangles, {} deforming, {} rigidly moving)\n\
         {}\
         lights: {} emissive triangles{}; {}\n\
         materials: {}\n\
         image: {}x{}, {} spp, max depth {}, seed {}, {:?} integrator, {:?} sampler, roulette {:?} after {} segments\n",
        g.meshes.len(),
        g.triangle_count(),
        moving_meshes,
        g.instances.iter().filter(|i| i.is_moving()).count(),
        if g.instances.is_empty() {
            String::new()
        } else {
            // Rigidly moving shapes are instances of one-mesh prototypes of their own.
            format!(
                "instancing: {} prototypes, {} instances, {} triangles placed\n",
                g.prototypes.len(),
                g.instances.len(),
                g.instanced_triangle_count()
            )
        },
        scene.lights.triangle_count(),
        match scene.lights.environment() {
            Some(e) => match (e.constant_radiance(), e.map()) {
                (Some(c), _) => format!(
                    ", environment {:?} ({})",
                    c.to_array(),
                    match e.sampling() {
                        EnvSampling::Importance => "sampled by the cosine at the receiver",
                        EnvSampling::Uniform => "sampled uniformly over the sphere",
                    }
                ),
                (None, Some(m)) => format!(
                    ", environment map {} ({}x{}, rotate {}°, scale {}, {} sampling)",
                    m.source().path.display(),
                    m.resolution().0,
                    m.resolution().1,
                    m.source().rotate_degrees,
                    m.source().scale,
                    m.sampling()
                ),
                (None, None) => String::new(),
            },
            None => String::new(),
        },
        light_choice_line(scene),
        scene.info.material_names.len(),
        s.width,
        s.height,
        s.spp,
        s.max_depth,
        s.seed,
        s.integrator,
        s.sampler,
        s.roulette,
        s.roulette_depth,
    );
    if scene.info.textures > 0 {
        out.push_str(&format!(
            "textures: {} image(s), {:.1} MiB of texels\n",
            scene.info.textures,
            scene.info.texture_bytes as f64 / (1 << 20) as f64
        ));
    }
    out.push_str(&format!(
        "features: {}\n",
        if scene.info.features.is_empty() {
            "none beyond the basics".to_string()
        } else {
            scene.info.features.join(", ")
        }
    ));
    for w in &scene.info.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    out
}

/// Runs `ember check`.
pub fn run(args: CheckArgs) -> Result<()> {
    let scene = load_scene(&args.scene)?;
    print!("{}: ok\n{}", args.scene.display(), summary(&scene));
    Ok(())
}

/// How the scene's light is chosen at each vertex, and why where the setting was not met.
fn light_choice_line(scene: &Scene) -> String {
    let asked = scene.settings.light_choice;
    match (scene.lights.sampler().is_spatial(), asked) {
        (true, _) => "chosen by their estimated contribution at the receiver".into(),
        (false, LightChoice::Power) => "chosen by power".into(),
        (false, LightChoice::Spatial) => format!(
            "chosen by power (not spatially: {})",
            scene.lights.spatial_refusal().unwrap_or("?")
        ),
    }
}
