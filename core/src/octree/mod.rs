//! The occupancy octree Λ of the paper (§III): OctoMap's probabilistic voxel
//! map (Hornung et al., *Autonomous Robots* 2013) in a fixed pool of 8-byte
//! nodes, with an OctoMap-exact ray-cast integrator, a fast hierarchical
//! projective integrator, and OctoMap `.bt` interchange. Per-voxel entropy is
//! the paper's Eq (7).
//!
//! # Semantics (OctoMap 1.9, exactly)
//! - 16 levels below the root; voxel keys `floor(coord · (1/res)) + 32768` in
//!   `f64` ([`Grid::coord_to_key`]), so a key names the same voxel as OctoMap's.
//! - Log-odds occupancy: hit `logodds(0.7)`, miss `logodds(0.4)`, clamped to
//!   `[logodds(0.1192), logodds(0.971)]`, occupied when `l ≥ logodds(0.5)`;
//!   all configurable ([`OccupancyParams`], [`OctreeConfig`]).
//! - Inner nodes hold the maximum of their children; eight known, childless,
//!   equal children are pruned into their parent; unknown = no node.
//! - One scan updates each voxel at most once; occupied wins over free.
//!
//! # Storage
//! [`Octree<S>`] works on caller-owned storage `S: AsRef<[Node]> + AsMut<[Node]>`
//! — a `Vec<Node>` or `Box<[Node]>` on the host, a `&'static mut [Node]` or an
//! array in firmware. A [`Node`] is 8 bytes (`size_of::<Node>() == 8`); inner
//! nodes' children live in blocks of eight nodes, the eight voxels of a
//! depth-15 node in one cell (two values at most, as after a scan) or four,
//! recycled through free lists when pruning (see [`tree`]). A full pool is [`OctreeError::OutOfNodes`] /
//! [`IntegrateError::OutOfNodes`]; the tree stays valid and the error says how
//! many voxel updates went in. Neither integrator allocates: their working
//! memory is caller-owned scratch ([`RaycastIntegrator::new`],
//! [`ProjectiveIntegrator::scratch_words`]).
//!
//! # Query API (for view selection, safety checks, visualisation)
//! Keys and coordinates — [`Grid`] via [`Octree::grid`]:
//! - [`Grid::point_to_key`] / [`Octree::key_of`] (`None` out of range or NaN),
//!   [`Grid::key_to_point`] / [`Octree::center_of`] (voxel centre),
//!   [`Grid::node_bounds`], [`Grid::node_center`], [`Grid::node_size`],
//!   [`Grid::box_keys`] (metric box → inclusive key box),
//!   [`Key::at_depth`], [`Key::child`], [`Key::child_index`],
//!   [`Key::octomap_at_depth`] (OctoMap's centred node keys).
//!
//! Point lookups:
//! - [`Octree::search`]`(key) -> Option<Leaf>`: the leaf covering the voxel —
//!   the voxel itself or a pruned coarser node — with its log-odds and depth;
//!   `None` = unknown. This is the per-voxel occupancy-probability lookup.
//! - [`Octree::search_depth`]`(key, depth)`: the node at a given depth on the
//!   path; an inner node's log-odds is the max of its children, so a value
//!   below the threshold proves every known voxel inside free.
//! - [`Octree::log_odds`], [`Octree::probability`], [`Octree::occupancy`]
//!   ([`Occupancy::Unknown`] / `Free` / `Occupied`), [`Octree::occupancy_at`]
//!   (metric point), [`Octree::is_free`], [`Octree::is_occupied`],
//!   [`Octree::is_unknown`], [`Octree::entropy`] (Eq 7, nats; unknown = ln 2),
//!   [`bernoulli_entropy`], [`probability`], [`logodds`].
//!
//! Iteration (no allocation; each [`Leaf`] has its minimum-corner key, depth
//! and log-odds, and covers [`Leaf::voxel_count`] voxels):
//! - [`Octree::leaves`], [`Octree::leaves_in_box`]`(min_key, max_key)`,
//!   [`Octree::leaves_in_aabb`] (metric box, e.g. a hand link's swept box or
//!   the object box of information gain), and
//!   [`Octree::leaves_in_box_to_depth`] (stop at a depth: coarse culling).
//!
//! Model and sizes: [`Octree::log_odds_model`] (the configured hit / miss
//! increments, clamping bounds and threshold as `f32` log-odds — what an
//! information-gain predictor adds for a hypothetical hit or miss),
//! [`Octree::resolution`], [`Octree::num_nodes`] (OctoMap's `size()`),
//! [`Octree::num_leaves`], [`Octree::bytes_used`] (pool bytes in live blocks),
//! [`Octree::capacity_bytes`].
//!
//! Rays: [`ray_keys`] visits the voxels of a segment exactly as OctoMap's
//! `computeRayKeys` (for visibility / occlusion tests through the map).
//!
//! Updates: [`Octree::integrate`] / [`Octree::update`] (OctoMap's
//! `updateNode`), [`Octree::set_log_odds`], [`Octree::prune`],
//! [`Octree::clear`]; whole depth images through the integrators below.
//!
//! # Integrators
//! - [`RaycastIntegrator`] (the reference): per-ray 3D DDA with OctoMap's
//!   arithmetic and max-range rule; for the same points it produces OctoMap's
//!   map voxel for voxel — its `.bt` output is byte-identical to OctoMap
//!   1.9.7's (tested against files OctoMap wrote).
//! - [`ProjectiveIntegrator`] (fast): top-down sweep projecting node boxes into
//!   a min/max depth pyramid; whole free subtrees in one update; exact voxel
//!   tests at the frontier. Where and why it can differ from the reference
//!   (ray-grazing ties, a micrometre in front of the lens) is documented in
//!   [`projective`]; on the `box-on-table` scan they differ on 2 of 9.47 M
//!   voxels at 2.5 mm.
//!
//! Both take a [`crate::depth::DepthFrame`] and [`ScanOptions`] (max range,
//! no-return pixels as free rays); a pixel without a return is ignored by
//! default; an image whose size does not match its camera is an error.
//!
//! # Interchange
//! [`write_bt`] / [`read_bt`]: OctoMap's binary `.bt` (`OcTree`), readable by
//! `octovis`, ROS and OctoMap's tools. [`compare()`] counts voxel-level
//! agreement between two maps.

pub mod bt;
pub mod compare;
pub mod iter;
pub mod key;
pub mod params;
pub mod projective;
pub mod raycast;
pub mod scan;
pub mod tree;

pub use bt::{BtError, BtHeader, bt_node_count, read_bt, read_bt_header, write_bt};
pub use compare::{Agreement, compare};
pub use iter::Leaves;
pub use key::{Grid, GridError, KEY_OFFSET, Key, TREE_DEPTH};
pub use params::{
    LogOddsModel, OccupancyParams, ParamError, bernoulli_entropy, logodds, probability,
};
pub use projective::ProjectiveIntegrator;
pub use raycast::{RaycastIntegrator, ray_keys, raycast_words_for};
pub use scan::{IntegrateError, ScanOptions, ScanReport, Segment, pixel_point, segment};
pub use tree::{Leaf, Node, NodeInfo, Occupancy, Octree, OctreeConfig, OctreeError, SweepCount};
