//! Contact-based view selection: the utility u1 of Eqs 2–6.
//!
//! For a planned grasp with contacts C = [(w_i, p_i, n_i)] and finger-link
//! normals F_τ = [f_1 … f_R] (at the last step of τ):
//!
//! - θ_ki = arccos(min(0, v_kᵀ n_i))  (Eq 2) — the quality of observing
//!   contact i from view k; π for a head-on view, π/2 from the side or behind;
//! - z_i = max_{j ∈ V} θ_ji  (Eq 3) — the best quality so far;
//! - σ(ξ_k, F_τ, c_i) = w_i Σ_r max(θ_ki, z_i) · (1 − sign(f_rᵀ n_i))/2  (Eq 4);
//! - u1(ξ_k) = Σ_i σ(ξ_k, F_τ, c_i)  (Eq 5), and ξ* = argmax over Ξ − V (Eq 6).
//!
//! The viewing direction v_k "always points towards the object": we take it
//! per contact, from the camera centre of view k to p_i, which is the line of
//! sight along which the sensor measures that point (for the far-away contact
//! of a narrow object this equals the optical axis). The contact normal n_i is
//! the normal of the surface the planner assumes the link touches, oriented
//! toward that link (for a link behind a thin one-sided cloud it is the
//! cloud's normal reversed); the switch (1 − sign(f_rᵀ n_i))/2 is 1 for links
//! whose pad faces the surface, ½ for a perpendicular pad, 0 otherwise. The
//! contacts are the planner's ([`crate::grasp::Contact`]); f_r are the outward
//! pad normals of the links in contact ([`crate::hand::Pad`]).

pub use crate::grasp::Contact;
use crate::math::Vec3;

/// Eq 2: θ_ki for a camera centred at `eye` observing contact `c`.
pub fn theta(eye: &Vec3, c: &Contact) -> f32 {
    let d = c.p - eye;
    let l = d.norm();
    if !(l > 1e-9) {
        return core::f32::consts::FRAC_PI_2;
    }
    let cos = (d / l).dot(&c.n);
    let m = if cos < 0.0 { cos } else { 0.0 };
    libm::acosf(m.clamp(-1.0, 1.0))
}

/// sign as in Eq 4: −1, 0 or 1.
fn sign(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Σ_r (1 − sign(f_rᵀ n))/2: how many finger links face the contact.
pub fn facing_links(finger_normals: &[Vec3], n: &Vec3) -> f32 {
    finger_normals
        .iter()
        .map(|f| (1.0 - sign(f.dot(n))) * 0.5)
        .sum()
}

/// Eq 3: z_i, the best θ for contact `c` over the visited camera centres
/// (π/2, the worst quality, when nothing has been visited).
pub fn best_quality<'a>(visited_eyes: impl IntoIterator<Item = &'a Vec3>, c: &Contact) -> f32 {
    visited_eyes
        .into_iter()
        .map(|e| theta(e, c))
        .fold(core::f32::consts::FRAC_PI_2, f32::max)
}

/// Eq 5: u1 of the view centred at `eye`, given each contact's z_i in `z`
/// (same order as `contacts`; missing entries count as π/2).
pub fn u1(eye: &Vec3, contacts: &[Contact], finger_normals: &[Vec3], z: &[f32]) -> f32 {
    contacts
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let zi = z.get(i).copied().unwrap_or(core::f32::consts::FRAC_PI_2);
            c.weight * theta(eye, c).max(zi) * facing_links(finger_normals, &c.n)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::{FRAC_PI_2, PI};

    fn c(w: f32, p: Vec3, n: Vec3) -> Contact {
        Contact {
            weight: w,
            p,
            n: n.normalize(),
            link: crate::hand::LinkId(1),
        }
    }

    #[test]
    fn theta_is_pi_head_on_and_half_pi_from_behind() {
        let k = c(1.0, Vec3::zeros(), Vec3::z());
        // Camera above looking down at a surface whose normal points up.
        assert!((theta(&Vec3::new(0.0, 0.0, 1.0), &k) - PI).abs() < 1e-5);
        // From below: v·n > 0, min(0, ·) = 0 → π/2.
        assert!((theta(&Vec3::new(0.0, 0.0, -1.0), &k) - FRAC_PI_2).abs() < 1e-6);
        // 45°: arccos(−cos 45°) = 3π/4.
        let t = theta(&Vec3::new(1.0, 0.0, 1.0), &k);
        assert!((t - 0.75 * PI).abs() < 1e-5, "{t}");
        // Degenerate: eye on the point.
        assert_eq!(theta(&Vec3::zeros(), &k), FRAC_PI_2);
    }

    #[test]
    fn finger_switch_counts_opposing_pads() {
        let n = Vec3::z();
        // A pad facing down onto an up-facing surface counts 1, one facing up
        // counts 0, a perpendicular pad counts ½.
        assert_eq!(facing_links(&[-Vec3::z()], &n), 1.0);
        assert_eq!(facing_links(&[Vec3::z()], &n), 0.0);
        assert_eq!(facing_links(&[Vec3::x()], &n), 0.5);
        assert_eq!(facing_links(&[-Vec3::z(), Vec3::z(), -Vec3::z()], &n), 2.0);
    }

    #[test]
    fn u1_hand_computed() {
        // Two contacts on opposite sides of a thin plate at x = 0: the front
        // one (normal −x, toward a finger at x < 0) and the back one (normal
        // +x, toward the thumb at x > 0). F_τ: finger pad +x, thumb pad −x.
        let front = c(1.0, Vec3::zeros(), -Vec3::x());
        let back = c(0.5, Vec3::zeros(), Vec3::x());
        let fingers = [Vec3::x(), -Vec3::x()];
        let contacts = [front, back];
        // Only the front has been seen, head-on, from x = −1: z = [π, π/2].
        let visited = [Vec3::new(-1.0, 0.0, 0.0)];
        let z = [
            best_quality(&visited, &front),
            best_quality(&visited, &back),
        ];
        assert!((z[0] - PI).abs() < 1e-5 && (z[1] - FRAC_PI_2).abs() < 1e-6);
        // View from behind (x = +1): front keeps z = π, back improves to π.
        let behind = u1(&Vec3::new(1.0, 0.0, 0.0), &contacts, &fingers, &z);
        let want_behind = 1.0 * PI * 1.0 + 0.5 * PI * 1.0;
        assert!(
            (behind - want_behind).abs() < 1e-4,
            "{behind} vs {want_behind}"
        );
        // View again from the front: nothing improves.
        let again = u1(&Vec3::new(-1.0, 0.0, 0.0), &contacts, &fingers, &z);
        let want_again = 1.0 * PI + 0.5 * FRAC_PI_2;
        assert!((again - want_again).abs() < 1e-4);
        assert!(behind > again, "the back side is worth looking at");
    }

    #[test]
    fn best_quality_with_no_views_is_worst() {
        let k = c(1.0, Vec3::zeros(), Vec3::z());
        assert_eq!(best_quality(core::iter::empty(), &k), FRAC_PI_2);
    }
}
