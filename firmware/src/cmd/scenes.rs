//! `gazegrasp scenes`: lists the built-in scenes — the paper's 14 test objects,
//! each resting alone at the workspace centre — with their sizes and masses.

use anyhow::Result;
use gazegrasp_sim::objects::BUILTIN_OBJECTS;

/// Arguments of `gazegrasp scenes`.
#[derive(clap::Args, Debug)]
pub struct ScenesArgs {}

/// Prints the table of built-in scenes.
pub fn run(_a: &ScenesArgs) -> Result<()> {
    println!(
        "{:<12} {:>17}  {:>9}  {:>9}  description",
        "name", "size x×y×z (mm)", "wall (mm)", "mass (kg)"
    );
    for o in &BUILTIN_OBJECTS {
        let [x, y, z] = o.dims_mm;
        let wall = o.wall_mm.map_or("solid".to_string(), |w| format!("{w:.1}"));
        println!(
            "{:<12} {:>17}  {:>9}  {:>9.2}  {}",
            o.name,
            format!("{x:.0} × {y:.0} × {z:.0}"),
            wall,
            o.mass_kg,
            o.description
        );
    }
    println!(
        "\nScene files (*.toml, sim/src/scene_file.rs) place OBJ/STL meshes or built-ins on the table; \
         e.g. sim/scenes/sample.toml."
    );
    Ok(())
}
