//! The candidate view set Ξ of the paper (Section IV): 34 camera poses on two
//! concentric hemispheres around the workspace centre, each looking at it.
//!
//! The paper says only "thirty-four roughly evenly spaced locations on two
//! concentric view hemispheres pointing at the centre of the workspace". Here
//! each hemisphere carries 17 views on a Fibonacci (golden-angle) lattice over
//! the spherical cap between the elevations `min_elevation` and
//! `max_elevation`: heights uniform in sin(elevation) (equal-area bands), the
//! azimuth advancing by the golden angle, the inner shell's azimuths offset by
//! half a golden angle so the two shells interleave. Views lower than
//! `min_elevation` would look across the table at grazing incidence and are
//! left out; views above `max_elevation` are left out so the image "up"
//! direction (the projection of world +z, [`crate::math::look_at`]) stays well
//! defined and consistent from view to view.
//!
//! Default radii: 0.60 m (inner) and 0.80 m (outer), both inside the Carmine's
//! 0.35–1.4 m range with room for the objects: the top of the tallest built-in
//! object (268 mm) stays ≥ 0.35 m from every inner view, and the far table edge
//! behind a 0.15 m object stays under 1.4 m from every outer view.
//!
//! Index 0, `head(Ξ)`, is the fixed first view: the highest view of the outer
//! hemisphere (elevation ≈ 78°, slightly off the vertical). Views are ordered
//! outer shell first, each shell from high to low. The optical +z axis of every
//! pose is v_k, the viewing direction of the paper's Eq. 2, pointing at the
//! centre.

use crate::math::{Pose, Vec3, look_at};

/// Number of candidate views, |Ξ|.
pub const VIEW_COUNT: usize = 34;

/// Views per hemisphere.
pub const VIEWS_PER_SHELL: usize = VIEW_COUNT / 2;

/// The index of `head(Ξ)`.
pub const HEAD_VIEW: usize = 0;

/// Errors of the view set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewError {
    /// A view index outside Ξ.
    OutOfRange {
        /// The index asked for.
        index: usize,
    },
    /// The configuration is not usable (non-finite, radii not positive or not
    /// increasing, elevations outside (0°, 90°) or not increasing).
    BadConfig,
}

impl core::fmt::Display for ViewError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ViewError::OutOfRange { index } => {
                write!(
                    f,
                    "view {index} is outside the {VIEW_COUNT} candidate views"
                )
            }
            ViewError::BadConfig => f.write_str("view set configuration is invalid"),
        }
    }
}

impl core::error::Error for ViewError {}

/// How Ξ is laid out.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewSetConfig {
    /// The workspace centre every view looks at, world frame.
    pub centre: Vec3,
    /// Radius of the inner hemisphere, metres.
    pub inner_radius: f32,
    /// Radius of the outer hemisphere, metres.
    pub outer_radius: f32,
    /// Lowest elevation above the horizontal plane through the centre, radians.
    pub min_elevation: f32,
    /// Highest elevation, radians.
    pub max_elevation: f32,
}

impl Default for ViewSetConfig {
    /// Centre 7 cm above the table origin, radii 0.60 / 0.80 m, elevations
    /// 25°–85°.
    fn default() -> ViewSetConfig {
        ViewSetConfig {
            centre: Vec3::new(0.0, 0.0, 0.07),
            inner_radius: 0.60,
            outer_radius: 0.80,
            min_elevation: 25.0 * core::f32::consts::PI / 180.0,
            max_elevation: 85.0 * core::f32::consts::PI / 180.0,
        }
    }
}

impl ViewSetConfig {
    /// Checks the configuration.
    pub fn validate(&self) -> Result<(), ViewError> {
        let c = &self.centre;
        let finite = c.x.is_finite()
            && c.y.is_finite()
            && c.z.is_finite()
            && self.inner_radius.is_finite()
            && self.outer_radius.is_finite()
            && self.min_elevation.is_finite()
            && self.max_elevation.is_finite();
        let half_pi = core::f32::consts::FRAC_PI_2;
        if !finite
            || !(self.inner_radius > 0.0)
            || !(self.outer_radius > self.inner_radius)
            || !(self.min_elevation > 0.0)
            || !(self.max_elevation > self.min_elevation)
            || !(self.max_elevation < half_pi)
        {
            return Err(ViewError::BadConfig);
        }
        Ok(())
    }
}

/// The candidate view set Ξ: [`VIEW_COUNT`] poses `world_from_camera`.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewSet {
    config: ViewSetConfig,
    poses: [Pose; VIEW_COUNT],
}

/// The golden angle, radians: π(3 − √5).
const GOLDEN_ANGLE: f32 = 2.399_963_2;

impl ViewSet {
    /// Builds Ξ from a configuration.
    pub fn new(config: ViewSetConfig) -> Result<ViewSet, ViewError> {
        config.validate()?;
        let mut poses = [Pose::identity(); VIEW_COUNT];
        let z_lo = libm::sinf(config.min_elevation);
        let z_hi = libm::sinf(config.max_elevation);
        for (shell, (radius, phase)) in [
            (config.outer_radius, 0.0f32),
            (config.inner_radius, 0.5 * GOLDEN_ANGLE),
        ]
        .into_iter()
        .enumerate()
        {
            for i in 0..VIEWS_PER_SHELL {
                // Equal-area bands from the top down, point at the band's middle.
                let s = z_hi - (i as f32 + 0.5) * (z_hi - z_lo) / VIEWS_PER_SHELL as f32;
                let ring = libm::sqrtf((1.0 - s * s).max(0.0));
                let az = phase + i as f32 * GOLDEN_ANGLE;
                let dir = Vec3::new(ring * libm::cosf(az), ring * libm::sinf(az), s);
                let eye = config.centre + dir * radius;
                poses[shell * VIEWS_PER_SHELL + i] = look_at(eye, config.centre, Vec3::z());
            }
        }
        Ok(ViewSet { config, poses })
    }

    /// Ξ with the default configuration.
    pub fn standard() -> ViewSet {
        // The default configuration always validates (tested), so the fallback
        // below is never taken; it keeps this constructor panic-free.
        ViewSet::new(ViewSetConfig::default()).unwrap_or(ViewSet {
            config: ViewSetConfig::default(),
            poses: [Pose::identity(); VIEW_COUNT],
        })
    }

    /// The configuration Ξ was built from.
    pub fn config(&self) -> &ViewSetConfig {
        &self.config
    }

    /// Pose ξ_k, `world_from_camera`.
    pub fn get(&self, k: usize) -> Result<&Pose, ViewError> {
        self.poses.get(k).ok_or(ViewError::OutOfRange { index: k })
    }

    /// `head(Ξ)`, the fixed first view.
    pub fn head(&self) -> &Pose {
        &self.poses[HEAD_VIEW]
    }

    /// All poses, in index order.
    pub fn poses(&self) -> &[Pose; VIEW_COUNT] {
        &self.poses
    }

    /// The viewing direction v_k (unit, world frame) of view `k`.
    pub fn direction(&self, k: usize) -> Result<Vec3, ViewError> {
        Ok(self.get(k)?.rotation * Vec3::z())
    }

    /// Which hemisphere view `k` is on: 0 outer, 1 inner.
    pub fn shell(&self, k: usize) -> Result<usize, ViewError> {
        self.get(k)?;
        Ok(k / VIEWS_PER_SHELL)
    }

    /// Number of views, always [`VIEW_COUNT`].
    pub fn len(&self) -> usize {
        VIEW_COUNT
    }

    /// Always false: Ξ is never empty.
    pub fn is_empty(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Point3;

    #[test]
    fn thirty_four_distinct_views_look_at_the_centre_from_range() {
        let xi = ViewSet::standard();
        let c = xi.config().centre;
        assert_eq!(xi.len(), 34);
        for (k, p) in xi.poses().iter().enumerate() {
            let eye = p.translation.vector;
            let v = xi.direction(k).unwrap();
            let to_c = (c - eye).normalize();
            assert!(
                (v - to_c).norm() < 1e-5,
                "view {k} does not look at the centre"
            );
            let r = (eye - c).norm();
            let want = if k < 17 { 0.80 } else { 0.60 };
            assert!((r - want).abs() < 1e-5, "view {k} radius {r}");
            // Inside the Carmine's range with room for the object.
            assert!(r > 0.35 + 0.15 && r < 1.4 - 0.3);
            // Above the table, looking down.
            assert!(eye.z > c.z && v.z < 0.0);
            // Image up is world up: camera −y has a positive z component.
            let up = p.rotation * -Vec3::y();
            assert!(up.z > 0.0, "view {k} image is upside down");
            // The rotation is orthonormal and maps the optical origin to the eye.
            assert!(((p * Point3::origin()).coords - eye).norm() < 1e-6);
            for q in xi.poses().iter().skip(k + 1) {
                assert!(
                    (q.translation.vector - eye).norm() > 0.05,
                    "views too close"
                );
            }
        }
    }

    #[test]
    fn views_are_roughly_even() {
        // Nearest-neighbour angular spacing on each shell within a factor 2.5.
        let xi = ViewSet::standard();
        for shell in 0..2 {
            let dirs: [Vec3; 17] = core::array::from_fn(|i| -xi.direction(shell * 17 + i).unwrap());
            let mut nn = [f32::INFINITY; 17];
            for i in 0..17 {
                for j in 0..17 {
                    if i != j {
                        nn[i] = nn[i].min(dirs[i].dot(&dirs[j]).clamp(-1.0, 1.0).acos());
                    }
                }
            }
            let lo = nn.iter().cloned().fold(f32::INFINITY, f32::min);
            let hi = nn.iter().cloned().fold(0.0, f32::max);
            assert!(hi / lo < 2.5, "shell {shell}: spacing {lo}..{hi}");
        }
    }

    #[test]
    fn head_is_high_and_slightly_off_axis() {
        let xi = ViewSet::standard();
        let v = xi.direction(HEAD_VIEW).unwrap();
        let elev = (-v.z).asin().to_degrees();
        assert!(elev > 70.0 && elev < 85.0, "elevation {elev}");
        assert_eq!(xi.head(), xi.get(0).unwrap());
        for k in 1..17 {
            assert!(xi.get(k).unwrap().translation.z <= xi.head().translation.z);
        }
    }

    #[test]
    fn out_of_range_and_bad_config_are_errors() {
        let xi = ViewSet::standard();
        assert_eq!(xi.get(34), Err(ViewError::OutOfRange { index: 34 }));
        assert_eq!(
            xi.direction(usize::MAX),
            Err(ViewError::OutOfRange { index: usize::MAX })
        );
        let c = ViewSetConfig {
            inner_radius: 0.9,
            ..Default::default()
        };
        assert_eq!(ViewSet::new(c), Err(ViewError::BadConfig));
        let mut c = ViewSetConfig::default();
        c.centre.x = f32::NAN;
        assert_eq!(ViewSet::new(c), Err(ViewError::BadConfig));
        let c = ViewSetConfig {
            max_elevation: 2.0,
            ..Default::default()
        };
        assert_eq!(ViewSet::new(c), Err(ViewError::BadConfig));
        assert!(ViewSet::new(ViewSetConfig::default()).is_ok());
    }
}
