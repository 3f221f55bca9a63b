//! Lights: every triangle of an emitting mesh, and the environment (constant or a map).

use super::Builder;
use crate::accel::SceneGeometry;
use crate::light::{read_latlong, Emitter, EnvMapSource, Environment, EnvironmentMap, Lights};
use crate::math::Rgb;
use crate::scene::desc::EnvironmentDesc;
use crate::scene::error::SceneError;
use crate::scene::MeshShading;
use toml::Spanned;

impl Builder<'_> {
    /// The environment of `[environment]`: `radiance`, or `map` with `rotate`, `scale`
    /// and `sampling`. Reads the map (relative to the scene file).
    pub(super) fn environment(
        &mut self,
        e: &Spanned<EnvironmentDesc>,
    ) -> Result<Environment, SceneError> {
        let d = e.get_ref();
        let map_keys = [
            ("rotate", d.rotate.as_ref().map(Spanned::span)),
            ("scale", d.scale.as_ref().map(Spanned::span)),
        ];
        let sampling = d
            .sampling
            .as_ref()
            .map_or_else(Default::default, |s| *s.get_ref());
        match (&d.radiance, &d.map) {
            (Some(r), None) => {
                if let Some((key, Some(span))) = map_keys.iter().find(|(_, s)| s.is_some()) {
                    return Err(self.err(
                        span.clone(),
                        format!("key `{key}` applies to an environment `map` only"),
                    ));
                }
                Ok(Environment::Constant {
                    radiance: Rgb::from(r.get_ref().0),
                    sampling,
                })
            }
            (Some(r), Some(_)) => Err(self.err(
                r.span(),
                "an environment has either `radiance` or `map`, not both (use `scale` to tint or dim a map)",
            )),
            (None, None) => Err(self.err(
                e.span(),
                "an environment needs `radiance` (a colour) or `map` (an .hdr or .exr file)",
            )),
            (None, Some(file)) => {
                let path = self.dir.join(file.get_ref());
                if !path.is_file() {
                    let why = if path.exists() {
                        format!(
                            "environment map `{}` is not a readable file ({})",
                            file.get_ref(),
                            path.display()
                        )
                    } else {
                        format!(
                            "environment map `{}` not found (looked for {})",
                            file.get_ref(),
                            path.display()
                        )
                    };
                    return Err(self.err(file.span(), why));
                }
                let image = read_latlong(&path).map_err(|err| {
                    self.err(
                        file.span(),
                        format!("environment map `{}`: {err}", file.get_ref()),
                    )
                })?;
                if image.width != 2 * image.height {
                    self.warnings.push(format!(
                        "environment map `{}` is {}x{}: a lat-long map is usually twice as wide as high",
                        file.get_ref(),
                        image.width,
                        image.height
                    ));
                }
                self.features.insert("environment map".into());
                self.files.push(path.clone());
                let source = EnvMapSource {
                    path,
                    rotate_degrees: d.rotate.as_ref().map_or(0.0, |r| r.get_ref().0),
                    scale: d.scale.as_ref().map_or(1.0, |s| s.get_ref().0),
                };
                Ok(Environment::Map(Box::new(EnvironmentMap::new(
                    image, source, sampling,
                ))))
            }
        }
    }
}

/// The scene's lights, chosen among as `choice` asks; records in `shading` where each
/// emitter's triangle lights start.
pub(super) fn build(
    geometry: &SceneGeometry,
    shading: &mut [MeshShading],
    environment: Option<Environment>,
    choice: crate::light::LightChoice,
) -> Lights {
    let emitters: Vec<(usize, Emitter)> = shading
        .iter()
        .enumerate()
        .filter_map(|(m, s)| {
            let radiance = s.emission?;
            Some((
                m,
                Emitter {
                    mesh: m as u32,
                    instance: s.instance,
                    radiance,
                    two_sided: s.two_sided,
                },
            ))
        })
        .collect();
    let list: Vec<Emitter> = emitters.iter().map(|(_, e)| *e).collect();
    let (lights, offsets) = Lights::build(geometry, &list, environment, choice);
    for ((m, _), first) in emitters.iter().zip(offsets) {
        shading[*m].light_offset = Some(first);
    }
    lights
}
