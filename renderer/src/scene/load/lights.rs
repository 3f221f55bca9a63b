//! Lights: every triangle of an emitting mesh, and the environment.

use crate::accel::SceneGeometry;
use crate::light::{Emitter, Environment, Lights};
use crate::math::Rgb;
use crate::scene::desc::EnvironmentDesc;
use crate::scene::MeshShading;

/// The scene's lights; records in `shading` where each emitter's triangle lights start.
pub(super) fn build(
    geometry: &SceneGeometry,
    shading: &mut [MeshShading],
    environment: Option<&EnvironmentDesc>,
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
    let env = environment.map(|e| Environment::Constant(Rgb::from(e.radiance.0)));
    let list: Vec<Emitter> = emitters.iter().map(|(_, e)| *e).collect();
    let (lights, offsets) = Lights::build(geometry, &list, env);
    for ((m, _), first) in emitters.iter().zip(offsets) {
        shading[*m].light_offset = Some(first);
    }
    lights
}
