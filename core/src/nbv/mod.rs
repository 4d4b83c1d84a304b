//! View selection: the three criteria of Section III.
//!
//! - [`contact`]: contact-based views, u1 (Eqs 2–6);
//! - [`gain`]: per-voxel information gain (Eqs 7–12);
//! - [`grid`]: the dense voxel block and the frustum-culling visibility pass
//!   that turns gains into u2 (Eq 13, Fig. 5) for Λ_object (Eq 14) and Λc
//!   (Eq 17);
//! - [`safety`]: κ and p_collision over Λc (Eqs 15–16).

pub mod contact;
pub mod gain;
pub mod grid;
pub mod safety;
