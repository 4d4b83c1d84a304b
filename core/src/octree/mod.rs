//! The occupancy octree Λ of the paper (§III-B): OctoMap's probabilistic
//! voxel map (Hornung et al., Autonomous Robots 2013) in a fixed pool of
//! 8-byte nodes, with OctoMap-exact ray-cast integration, a fast hierarchical
//! projective integrator, and OctoMap `.bt` interchange.
//!
//! (API summary filled in below.)

pub mod bt;
pub mod compare;
pub mod iter;
pub mod key;
pub mod params;
pub mod projective;
pub mod raycast;
pub mod scan;
pub mod tree;

pub use bt::{BtError, BtHeader, read_bt, write_bt};
pub use compare::{Agreement, compare};
pub use iter::Leaves;
pub use key::{Grid, GridError, KEY_OFFSET, Key, TREE_DEPTH};
pub use params::{
    LogOddsModel, OccupancyParams, ParamError, bernoulli_entropy, logodds, probability,
};
pub use projective::ProjectiveIntegrator;
pub use raycast::{RaycastIntegrator, ray_keys};
pub use scan::{IntegrateError, ScanOptions, ScanReport, pixel_point};
pub use tree::{Leaf, Node, NodeInfo, Occupancy, Octree, OctreeConfig, OctreeError, SweepCount};
