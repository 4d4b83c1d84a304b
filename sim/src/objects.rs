//! The paper's 14 test objects (Arruda et al. 2016, Fig. 7 and Table I) as meshes
//! generated in code.
//!
//! Each object is built in its stable resting pose, with its origin at the
//! centre of its footprint on the table (bounding box centred on the z axis,
//! lowest point at z = 0), so placing it on a table is a translation and a yaw.
//! Sizes are those of the everyday items the names describe (a 330 ml can is
//! 66 × 115 mm); the paper does not publish its objects' dimensions, so these
//! are realistic stand-ins, not measurements of the originals. Thin-walled
//! objects are two-sided shells with real wall thickness (glass2's wall is
//! 1.6 mm), so a camera on one side sees only the near wall. The mass is that
//! of the real item (used by the grasp judge); the centre of mass is the
//! centroid of the mesh's solid, except where the item is not uniform.
//!
//! | name | what | size x × y × z (mm) | wall (mm) | mass (kg) |
//! |---|---|---|---|---|
//! | bowl_small | ceramic bowl, foot ring | 132 × 132 × 55 | 3.5 | 0.25 |
//! | bucket | plastic bucket, wire handle resting on the rim | 175 × 164 × 154 | 2.0 | 0.20 |
//! | chopsticks | a pair of square-section chopsticks, lying | 230 × 23 × 7 | solid | 0.02 |
//! | coke | 330 ml can (full), necked top | 66 × 66 × 115 | solid | 0.35 |
//! | cup1 | plastic drinking cup, no handle | 80 × 80 × 95 | 1.5 | 0.03 |
//! | dustpan | hand dustpan with handle | 220 × 329 × 80 | 2.5 | 0.15 |
//! | glass2 | thin-walled drinking glass, open top | 75 × 75 × 120 | 1.6 | 0.22 |
//! | guttering | half-round gutter section, opening up | 200 × 118 × 60 | 2.0 | 0.12 |
//! | jug | ceramic jug with handle and spout | 168 × 120 × 193 | 3.0 | 0.45 |
//! | mrmuscle | trigger spray bottle (500 ml, full) | 118 × 60 × 268 | solid | 0.55 |
//! | mug1 | ceramic mug with handle | 119 × 82 × 95 | 4.0 | 0.35 |
//! | rennie | small carton (Rennie tablets) | 96 × 55 × 20 | solid | 0.04 |
//! | stand2 | thin phone/display stand: base, back plate, lip | 100 × 90 × 122 | 3.0 | 0.10 |
//! | toothpaste | toothpaste carton | 190 × 45 × 38 | solid | 0.15 |
//!
//! [`BuiltinObject::dims_mm`] holds the same sizes and a test checks them
//! against the generated meshes.

use crate::mesh::{
    MM, Mesh, bezier, cuboid, extrude_band, hexahedron, lathe, plate, revolve, tube, vessel_profile,
};
use gazegrasp_core::math::{Point3, Vec3};

/// Angular resolution of surfaces of revolution (segments per turn).
const SEG: usize = 96;

/// One built-in object: its name, description, documented size and mass, and
/// the function that generates its mesh.
#[derive(Clone, Copy, Debug)]
pub struct BuiltinObject {
    /// The paper's name for the object (Table I), in snake case.
    pub name: &'static str,
    /// What the object is.
    pub description: &'static str,
    /// Documented bounding-box size x, y, z in mm (resting pose).
    pub dims_mm: [f32; 3],
    /// Wall thickness in mm for shells, `None` for solids.
    pub wall_mm: Option<f32>,
    /// Mass in kg.
    pub mass_kg: f32,
    build: fn() -> Mesh,
}

impl BuiltinObject {
    /// Generates the mesh in the resting pose (metres, origin at the footprint
    /// centre, lowest point at z = 0).
    pub fn mesh(&self) -> Mesh {
        (self.build)().rest_on_origin()
    }
}

/// The 14 objects, in the order of the paper's Table I.
pub const BUILTIN_OBJECTS: [BuiltinObject; 14] = [
    BuiltinObject {
        name: "bowl_small",
        description: "ceramic bowl with a foot ring",
        dims_mm: [132.0, 132.0, 55.0],
        wall_mm: Some(3.5),
        mass_kg: 0.25,
        build: bowl_small,
    },
    BuiltinObject {
        name: "bucket",
        description: "plastic bucket, wire handle resting on the rim",
        dims_mm: [175.0, 164.0, 154.0],
        wall_mm: Some(2.0),
        mass_kg: 0.20,
        build: bucket,
    },
    BuiltinObject {
        name: "chopsticks",
        description: "a pair of square-section chopsticks lying side by side",
        dims_mm: [230.0, 23.0, 7.0],
        wall_mm: None,
        mass_kg: 0.02,
        build: chopsticks,
    },
    BuiltinObject {
        name: "coke",
        description: "330 ml drinks can, full",
        dims_mm: [66.0, 66.0, 115.0],
        wall_mm: None,
        mass_kg: 0.35,
        build: coke,
    },
    BuiltinObject {
        name: "cup1",
        description: "plastic drinking cup without handle",
        dims_mm: [80.0, 80.0, 95.0],
        wall_mm: Some(1.5),
        mass_kg: 0.03,
        build: cup1,
    },
    BuiltinObject {
        name: "dustpan",
        description: "hand dustpan with a handle",
        dims_mm: [220.0, 329.0, 80.0],
        wall_mm: Some(2.5),
        mass_kg: 0.15,
        build: dustpan,
    },
    BuiltinObject {
        name: "glass2",
        description: "thin-walled drinking glass, open top",
        dims_mm: [75.0, 75.0, 120.0],
        wall_mm: Some(1.6),
        mass_kg: 0.22,
        build: glass2,
    },
    BuiltinObject {
        name: "guttering",
        description: "half-round gutter section, opening up",
        dims_mm: [200.0, 118.0, 60.0],
        wall_mm: Some(2.0),
        mass_kg: 0.12,
        build: guttering,
    },
    BuiltinObject {
        name: "jug",
        description: "ceramic jug with handle and spout",
        dims_mm: [168.0, 120.0, 193.0],
        wall_mm: Some(3.0),
        mass_kg: 0.45,
        build: jug,
    },
    BuiltinObject {
        name: "mrmuscle",
        description: "trigger spray bottle, 500 ml, full",
        dims_mm: [118.0, 60.0, 268.0],
        wall_mm: None,
        mass_kg: 0.55,
        build: mrmuscle,
    },
    BuiltinObject {
        name: "mug1",
        description: "ceramic mug with a handle",
        dims_mm: [119.0, 82.0, 95.0],
        wall_mm: Some(4.0),
        mass_kg: 0.35,
        build: mug1,
    },
    BuiltinObject {
        name: "rennie",
        description: "small carton of Rennie tablets",
        dims_mm: [96.0, 55.0, 20.0],
        wall_mm: None,
        mass_kg: 0.04,
        build: rennie,
    },
    BuiltinObject {
        name: "stand2",
        description: "thin phone/display stand: base plate, leaning back plate, front lip",
        dims_mm: [100.0, 90.0, 122.0],
        wall_mm: Some(3.0),
        mass_kg: 0.10,
        build: stand2,
    },
    BuiltinObject {
        name: "toothpaste",
        description: "toothpaste carton lying flat",
        dims_mm: [190.0, 45.0, 38.0],
        wall_mm: None,
        mass_kg: 0.15,
        build: toothpaste,
    },
];

/// Looks a built-in object up by name (case-insensitive; `-` and `_` are the
/// same).
pub fn builtin_object(name: &str) -> Option<&'static BuiltinObject> {
    let norm = |s: &str| s.to_ascii_lowercase().replace('-', "_");
    let want = norm(name);
    BUILTIN_OBJECTS.iter().find(|o| norm(o.name) == want)
}

/// Scales a list of (r, z) millimetre pairs to metres.
fn mm2(p: &[[f32; 2]]) -> Vec<[f32; 2]> {
    p.iter().map(|q| [q[0] * MM, q[1] * MM]).collect()
}

/// A millimetre vector in metres.
fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z) * MM
}

fn bowl_small() -> Mesh {
    // Foot ring (r 38–45 mm, 5 mm high), then a flaring wall to a 132 mm rim.
    let outer = mm2(&[
        [40.0, 0.0],
        [44.0, 0.0],
        [45.0, 5.0],
        [52.0, 12.0],
        [60.0, 25.0],
        [64.5, 40.0],
        [66.0, 55.0],
    ]);
    revolve(&vessel_profile(&outer, 3.5 * MM, 8.0 * MM), SEG)
}

fn bucket() -> Mesh {
    // Tapered body Ø125 → Ø160 over 140 mm with a rolled rim to Ø164.
    let outer = mm2(&[[62.5, 0.0], [79.0, 132.0], [82.0, 134.0], [82.0, 140.0]]);
    let mut m = revolve(&vessel_profile(&outer, 2.0 * MM, 2.5 * MM), SEG);
    // Lugs: bosses on ±x just below the rim, from mid-wall outward.
    let z_lug = 122.0;
    let r_wall = 62.5 + (79.0 - 62.5) * z_lug / 132.0 - 1.0;
    for s in [-1.0f32, 1.0] {
        m.append_closed(tube(
            &[v(s * r_wall, 0.0, z_lug), v(s * 86.0, 0.0, z_lug)],
            6.0 * MM,
            24,
        ));
    }
    // Wire handle (Ø5 mm), a half circle of radius 85 mm between the lugs,
    // fallen 70° from upright toward −y so it rests over the rim.
    let tilt = 70.0f32.to_radians();
    let path: Vec<Vec3> = (0..=48)
        .map(|i| {
            let a = core::f32::consts::PI * i as f32 / 48.0;
            let (x, h) = (85.0 * a.cos(), 85.0 * a.sin());
            v(x, -h * tilt.sin(), z_lug + h * tilt.cos())
        })
        .collect();
    m.append_closed(tube(&path, 2.5 * MM, 16));
    m
}

fn chopsticks() -> Mesh {
    // Each stick 230 mm, square section tapering from 7 mm to 4 mm, bottom flat
    // on the table; the pair 16 mm apart (centre to centre) at the middle, splayed 4°.
    let mut m = Mesh::new();
    for (y0, ang) in [(-8.0f32, 2.0f32), (8.0, -2.0)] {
        let (c, s) = (ang.to_radians().cos(), ang.to_radians().sin());
        let l = 230.0;
        // Section half-widths at the thick (x = 0) and thin (x = l) ends.
        let (w0, w1, h0, h1) = (3.5, 2.0, 7.0, 4.0);
        let corner = |x: f32, dy: f32, z: f32| {
            let xr = x * c - dy * s;
            let yr = x * s + dy * c + y0;
            v(xr - l / 2.0 * c, yr, z)
        };
        m.append_closed(hexahedron([
            corner(0.0, -w0, 0.0),
            corner(l, -w1, 0.0),
            corner(l, w1, 0.0),
            corner(0.0, w0, 0.0),
            corner(0.0, -w0, h0),
            corner(l, -w1, h1),
            corner(l, w1, h1),
            corner(0.0, w0, h0),
        ]));
    }
    m
}

fn coke() -> Mesh {
    // Standard 330 ml can: Ø66.2 × 115.2 mm, domed base on a stand ring,
    // necked top to a Ø54 rim, recessed lid.
    let prof = mm2(&[
        [0.0, 9.0],
        [21.0, 3.0],
        [24.5, 0.0],
        [27.0, 0.0],
        [31.0, 3.5],
        [33.1, 10.0],
        [33.1, 100.0],
        [30.0, 106.0],
        [27.5, 110.0],
        [27.0, 113.5],
        [27.5, 115.2],
        [26.5, 115.2],
        [25.5, 111.5],
        [0.0, 111.5],
    ]);
    revolve(&prof, SEG)
}

fn cup1() -> Mesh {
    // Tapered plastic cup Ø56 → Ø80, 95 mm, rolled rim.
    let outer = mm2(&[[28.0, 0.0], [39.0, 92.0], [40.0, 93.0], [40.0, 95.0]]);
    revolve(&vessel_profile(&outer, 1.5 * MM, 2.0 * MM), SEG)
}

fn dustpan() -> Mesh {
    // Pan: floor 220 wide (x) × 200 deep (y from the lip at y = 0 to the back
    // at y = 200), 2.5 mm plastic; side walls rising from 10 mm at the lip to
    // 80 mm at the back; back wall 80 mm; a 130 mm handle out of the back.
    let t = 2.5;
    let (w, d, hb, hf) = (220.0, 200.0, 80.0, 10.0);
    let mut m = Mesh::new();
    m.append_closed(cuboid(v(-w / 2.0, 0.0, 0.0), v(w / 2.0, d, t)));
    m.append_closed(cuboid(v(-w / 2.0, d - t, 0.0), v(w / 2.0, d, hb)));
    for x0 in [-w / 2.0, w / 2.0 - t] {
        let x1 = x0 + t;
        m.append_closed(hexahedron([
            v(x0, 0.0, 0.0),
            v(x1, 0.0, 0.0),
            v(x1, d, 0.0),
            v(x0, d, 0.0),
            v(x0, 0.0, hf),
            v(x1, 0.0, hf),
            v(x1, d, hb),
            v(x0, d, hb),
        ]));
    }
    // Handle: a 28 × 14 mm beam from the back wall, rising 8°, ending 70 mm
    // above the table at y = 330.
    let (l, rise) = (130.0f32, 8.0f32.to_radians());
    let (cy, cz) = (l * rise.cos(), l * rise.sin());
    let z0 = 70.0 - cz - 7.0;
    m.append_closed(hexahedron([
        v(-14.0, d - 1.0, z0),
        v(14.0, d - 1.0, z0),
        v(14.0, d + cy, z0 + cz),
        v(-14.0, d + cy, z0 + cz),
        v(-14.0, d - 1.0, z0 + 14.0),
        v(14.0, d - 1.0, z0 + 14.0),
        v(14.0, d + cy, z0 + cz + 14.0),
        v(-14.0, d + cy, z0 + cz + 14.0),
    ]));
    m
}

fn glass2() -> Mesh {
    // Tumbler Ø62 → Ø75 over 120 mm, 1.6 mm wall, 8 mm heavy base.
    let outer = mm2(&[[31.0, 0.0], [37.5, 120.0]]);
    revolve(&vessel_profile(&outer, 1.6 * MM, 8.0 * MM), SEG)
}

fn guttering() -> Mesh {
    // Half-round gutter, outer radius 57 mm, 2 mm PVC, 200 mm long along x,
    // opening up, with a 3 mm bead along each top edge.
    let (ro, ri, n) = (57.0f32, 55.0f32, 48);
    let arc = |r: f32| -> Vec<[f32; 2]> {
        (0..=n)
            .map(|i| {
                let a = core::f32::consts::PI * (1.0 + i as f32 / n as f32);
                [r * a.cos() * MM, (ro + r * a.sin()) * MM]
            })
            .collect()
    };
    let mut m = extrude_band(&arc(ro), &arc(ri), -100.0 * MM, 100.0 * MM);
    for s in [-1.0f32, 1.0] {
        m.append_closed(tube(
            &[v(-100.0, s * 56.0, ro), v(100.0, s * 56.0, ro)],
            3.0 * MM,
            16,
        ));
    }
    m
}

/// Outer radius of the jug body at height z (mm), from its profile.
fn jug_outer() -> Vec<[f32; 2]> {
    vec![
        [48.0, 0.0],
        [56.0, 12.0],
        [60.0, 55.0],
        [58.0, 110.0],
        [51.0, 160.0],
        [48.0, 180.0],
        [50.0, 188.0],
    ]
}

fn jug() -> Mesh {
    // Bellied body Ø120 × 188 mm, 3 mm wall, a pouring spout pulled out of the
    // rim toward +x, a loop handle on −x.
    let outer = mm2(&jug_outer());
    let prof = vessel_profile(&outer, 3.0 * MM, 5.0 * MM);
    let smooth = |a: f32, b: f32, x: f32| {
        let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let mut m = Mesh::new();
    m.append_closed(lathe(&prof, SEG, |phi, r, z| {
        // The spout: a narrow lobe around φ = 0 growing over the top 40 mm.
        let lobe = phi.cos().max(0.0).powi(16);
        let s = smooth(148.0 * MM, 188.0 * MM, z) * lobe;
        let r2 = if r > 0.0 { r + 22.0 * MM * s } else { 0.0 };
        Point3::new(r2 * phi.cos(), r2 * phi.sin(), z + 5.0 * MM * s)
    }));
    // Handle: a Ø14 mm loop from z = 150 to z = 55 on −x, arriving radially at
    // mid-wall so its end caps are hidden inside the wall.
    let path = bezier(
        v(-53.0, 0.0, 150.0),
        v(-100.0, 0.0, 158.0),
        v(-100.0, 0.0, 50.0),
        v(-58.5, 0.0, 55.0),
        40,
    );
    m.append_closed(tube(&path, 7.0 * MM, 20));
    m
}

fn mrmuscle() -> Mesh {
    // Body: 100 × 60 mm elliptical bottle, 195 mm to the shoulder, necking to
    // Ø28 at 218–230 mm; trigger head on top with nozzle (+x) and trigger.
    let prof = mm2(&[
        [0.0, 0.0],
        [46.0, 0.0],
        [50.0, 4.0],
        [50.0, 170.0],
        [44.0, 195.0],
        [20.0, 214.0],
        [14.0, 218.0],
        [14.0, 232.0],
        [0.0, 232.0],
    ]);
    let smooth = |a: f32, b: f32, x: f32| {
        let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let mut m = Mesh::new();
    m.append_closed(lathe(&prof, SEG, |phi, r, z| {
        let sy = 0.6 + 0.4 * smooth(195.0 * MM, 216.0 * MM, z);
        Point3::new(r * phi.cos(), r * phi.sin() * sy, z)
    }));
    // Head: 80 × 32 × 38 mm block over the neck, from x = −25 to 55.
    m.append_closed(cuboid(v(-25.0, -16.0, 230.0), v(55.0, 16.0, 268.0)));
    // Nozzle.
    m.append_closed(tube(
        &[v(54.0, 0.0, 255.0), v(68.0, 0.0, 255.0)],
        6.0 * MM,
        20,
    ));
    // Trigger lever: a 16 mm wide plate hanging below the front of the head.
    m.append_closed(hexahedron([
        v(30.0, -8.0, 214.0),
        v(38.0, -8.0, 214.0),
        v(38.0, 8.0, 214.0),
        v(30.0, 8.0, 214.0),
        v(36.0, -8.0, 231.0),
        v(46.0, -8.0, 231.0),
        v(46.0, 8.0, 231.0),
        v(36.0, 8.0, 231.0),
    ]));
    m
}

fn mug1() -> Mesh {
    // Ø82 × 95 mm cylinder, 4 mm wall, 6 mm base, chamfered foot; a C handle on
    // −x (Ø10 mm section) standing 36 mm out of the wall.
    let outer = mm2(&[[39.0, 0.0], [41.0, 2.0], [41.0, 95.0]]);
    let mut m = revolve(&vessel_profile(&outer, 4.0 * MM, 6.0 * MM), SEG);
    let path = bezier(
        v(-39.0, 0.0, 80.0),
        v(-84.0, 0.0, 82.0),
        v(-84.0, 0.0, 18.0),
        v(-39.0, 0.0, 20.0),
        40,
    );
    m.append_closed(tube(&path, 5.0 * MM, 20));
    m
}

fn rennie() -> Mesh {
    cuboid(v(-48.0, -27.5, 0.0), v(48.0, 27.5, 20.0))
}

fn stand2() -> Mesh {
    // 3 mm plates: a 100 × 90 base, a 12 mm front lip at y = −45, and a back
    // plate 128 mm long rising from y = −25 at 70° toward +y.
    let t = 3.0;
    let mut m = Mesh::new();
    m.append_closed(cuboid(v(-50.0, -45.0, 0.0), v(50.0, 45.0, t)));
    m.append_closed(cuboid(v(-50.0, -45.0, 0.0), v(50.0, -45.0 + t, 15.0)));
    let a = 70.0f32.to_radians();
    let len = 128.0;
    m.append_closed(plate(
        v(-50.0, -25.0, 1.0),
        v(100.0, 0.0, 0.0),
        v(0.0, len * a.cos(), len * a.sin()),
        t * MM,
    ));
    m
}

fn toothpaste() -> Mesh {
    cuboid(v(-95.0, -22.5, 0.0), v(95.0, 22.5, 38.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_match_the_documented_sizes() {
        for o in &BUILTIN_OBJECTS {
            let b = o.mesh().aabb();
            let size = (b.max - b.min) / MM;
            for k in 0..3 {
                assert!(
                    (size[k] - o.dims_mm[k]).abs() <= 1.5,
                    "{}: axis {k} is {:.1} mm, documented {:.1}",
                    o.name,
                    size[k],
                    o.dims_mm[k]
                );
            }
            assert!(b.min.z.abs() < 1e-6, "{} does not rest at z = 0", o.name);
            assert!(o.mass_kg > 0.0);
        }
    }

    #[test]
    fn every_part_is_closed_and_outward() {
        for o in &BUILTIN_OBJECTS {
            let m = o.mesh();
            assert_eq!(m.open_edge_count(), 0, "{} has open edges", o.name);
            assert!(m.signed_volume() > 0.0, "{}", o.name);
        }
    }

    #[test]
    fn centre_of_mass_is_over_the_footprint() {
        // A stable resting pose: the centroid lies above the support region,
        // approximated by the footprint box of the vertices within 1 mm of z = 0.
        for o in &BUILTIN_OBJECTS {
            let m = o.mesh();
            let (_, c) = m.volume_and_centroid();
            let mut lo = Vec3::repeat(f32::INFINITY);
            let mut hi = Vec3::repeat(f32::NEG_INFINITY);
            for p in m.vertices.iter().filter(|p| p.z < 1e-3) {
                lo = lo.inf(&p.coords);
                hi = hi.sup(&p.coords);
            }
            assert!(
                c.x > lo.x && c.x < hi.x && c.y > lo.y && c.y < hi.y,
                "{}: centroid {c:?} outside support {lo:?}..{hi:?}",
                o.name
            );
        }
    }

    #[test]
    fn lookup_is_case_and_dash_insensitive() {
        assert_eq!(
            builtin_object("Bowl-Small").map(|o| o.name),
            Some("bowl_small")
        );
        assert!(builtin_object("nothing").is_none());
    }
}
