//! `gazegrasp map`: integrates scan directories into the occupancy octree
//! and writes it as an OctoMap `.bt` file.

use std::fs;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use cpu_time::ThreadTime;

use anyhow::{Context, Result, anyhow, bail};
use gazegrasp_core::depth::DepthFrame;
use gazegrasp_core::octree::{
    IntegrateError, Node, Octree, OctreeConfig, ProjectiveIntegrator, RaycastIntegrator,
    ScanOptions, ScanReport, write_bt,
};

use super::scan::ScanDir;

/// Which integrator to use.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegratorKind {
    /// Hierarchical projective integration (fast).
    Projective,
    /// Per-ray 3D DDA, voxel for voxel OctoMap's `insertPointCloud`.
    Raycast,
}

/// Arguments of `gazegrasp map`.
#[derive(clap::Args, Debug)]
pub struct MapArgs {
    /// Scan directories (each with camera.json and depth.png), integrated in order.
    #[arg(required = true)]
    pub scans: Vec<PathBuf>,
    /// Output `.bt` file.
    #[arg(long)]
    pub out: PathBuf,
    /// Voxel edge, metres.
    #[arg(long, default_value_t = 0.0025)]
    pub resolution: f64,
    /// Integrator.
    #[arg(long, value_enum, default_value_t = IntegratorKind::Projective)]
    pub integrator: IntegratorKind,
    /// OctoMap's max range, metres (rays beyond it only mark free space up to it).
    #[arg(long)]
    pub max_range: Option<f64>,
    /// Treat pixels without a return as free rays up to --max-range.
    #[arg(long, requires = "max_range")]
    pub no_return_free: bool,
    /// Node pool size, MiB (8 bytes per node).
    #[arg(long, default_value_t = 64)]
    pub pool_mib: usize,
    /// Ray-caster scratch, MiB.
    #[arg(long, default_value_t = 64)]
    pub scratch_mib: usize,
    /// Print one JSON object per scan and a summary.
    #[arg(long)]
    pub json: bool,
}

/// One integration and its cost.
#[derive(Clone, Copy, Debug)]
pub struct Timed {
    /// What went into the map.
    pub report: ScanReport,
    /// Wall-clock time of the integration call, ms.
    pub wall_ms: f64,
    /// CPU time of this thread during the call, ms (robust to other load).
    pub cpu_ms: f64,
}

/// The map plus the integrators' scratch, allocated once and reused.
pub struct Mapper {
    /// The map.
    pub tree: Octree<Vec<Node>>,
    raycast: RaycastIntegrator<Vec<u64>>,
    projective: Option<ProjectiveIntegrator<Vec<u32>>>,
}

impl Mapper {
    /// A mapper with a node pool of `pool_mib` MiB and `scratch_mib` MiB of
    /// ray-caster scratch.
    pub fn new(resolution: f64, pool_mib: usize, scratch_mib: usize) -> Result<Mapper> {
        let nodes = (pool_mib << 20) / 8;
        let tree = Octree::new(
            vec![Node::EMPTY; nodes.max(16)],
            OctreeConfig::new(resolution),
        )
        .map_err(|e| anyhow!("cannot make the octree: {e}"))?;
        Ok(Mapper {
            tree,
            raycast: RaycastIntegrator::new(vec![0u64; ((scratch_mib << 20) / 8).max(16)]),
            projective: None,
        })
    }

    /// Integrates one frame, timing the integration call alone.
    pub fn integrate(
        &mut self,
        frame: &DepthFrame<'_>,
        kind: IntegratorKind,
        opts: &ScanOptions,
    ) -> Result<Timed, IntegrateError> {
        let (wall, cpu) = (Instant::now(), ThreadTime::now());
        let report = match kind {
            IntegratorKind::Raycast => self.raycast.integrate_frame(&mut self.tree, frame, opts)?,
            IntegratorKind::Projective => {
                let need = ProjectiveIntegrator::<Vec<u32>>::scratch_words(&frame.intrinsics);
                let pi = match &mut self.projective {
                    Some(p) if p.scratch_len() >= need => p,
                    slot => slot.insert(ProjectiveIntegrator::new(vec![0u32; need])),
                };
                pi.integrate(&mut self.tree, frame, opts)?
            }
        };
        Ok(Timed {
            report,
            wall_ms: wall.elapsed().as_secs_f64() * 1e3,
            cpu_ms: cpu.elapsed().as_secs_f64() * 1e3,
        })
    }
}

/// Runs `gazegrasp map`.
pub fn run(a: &MapArgs) -> Result<()> {
    let opts = ScanOptions {
        max_range: a.max_range,
        no_return_as_free: a.no_return_free,
    };
    if let Some(r) = a.max_range {
        if !(r.is_finite() && r > 0.0) {
            bail!("--max-range must be a positive number of metres, not {r}");
        }
    }
    // Read every scan first: a bad file fails before any work.
    let scans = a
        .scans
        .iter()
        .map(|d| ScanDir::load(d))
        .collect::<Result<Vec<_>>>()?;
    let mut m = Mapper::new(a.resolution, a.pool_mib, a.scratch_mib)?;
    let mut total_ms = 0.0;
    let mut total_cpu_ms = 0.0;
    for (dir, scan) in a.scans.iter().zip(&scans) {
        let frame = scan.frame()?;
        let t = match m.integrate(&frame, a.integrator, &opts) {
            Ok(x) => x,
            Err(IntegrateError::OutOfNodes { integrated }) => bail!(
                "octree node pool ({} MiB) exhausted while integrating {}: {} free and {} occupied \
                 voxel updates went in before it stopped; no map written (raise --pool-mib)",
                a.pool_mib,
                dir.display(),
                integrated.free_voxels,
                integrated.occupied_voxels
            ),
            Err(e) => bail!("cannot integrate {}: {e}", dir.display()),
        };
        let (report, ms) = (t.report, t.wall_ms);
        total_ms += ms;
        total_cpu_ms += t.cpu_ms;
        let nodes = m.tree.num_nodes();
        let bytes = m.tree.bytes_used();
        if a.json {
            outln!(
                "{}",
                serde_json::json!({
                    "scan": dir.display().to_string(),
                    "integrate_ms": round3(ms),
                    "integrate_cpu_ms": round3(t.cpu_ms),
                    "nodes": nodes,
                    "bytes": bytes,
                    "free_voxels": report.free_voxels,
                    "occupied_voxels": report.occupied_voxels,
                })
            );
        } else {
            outln!(
                "{}: {:.1} ms ({:.1} ms CPU), {} free / {} occupied voxel updates, map {} nodes, {} bytes",
                dir.display(),
                ms,
                t.cpu_ms,
                report.free_voxels,
                report.occupied_voxels,
                nodes,
                bytes
            );
        }
    }
    let mut bt = Vec::new();
    write_bt(&m.tree, |b: &[u8]| {
        bt.extend_from_slice(b);
        Ok::<(), ()>(())
    })
    .map_err(|_| anyhow!("cannot encode the map"))?;
    if let Some(parent) = a.out.parent() {
        if !parent.as_os_str().is_empty() {
            fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
    }
    let mut f =
        fs::File::create(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    f.write_all(&bt)
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    let summary = serde_json::json!({
        "summary": {
            "scans": scans.len(),
            "integrator": format!("{:?}", a.integrator).to_lowercase(),
            "resolution": a.resolution,
            "integrate_ms": round3(total_ms),
            "integrate_cpu_ms": round3(total_cpu_ms),
            "nodes": m.tree.num_nodes(),
            "leaves": m.tree.num_leaves(),
            "bytes": m.tree.bytes_used(),
            "out": a.out.display().to_string(),
            "bt_bytes": bt.len(),
        }
    });
    if a.json {
        outln!("{summary}");
    } else {
        outln!(
            "map: {} scans, {:.1} ms integrating, {} nodes, {} bytes -> {} ({} bytes)",
            scans.len(),
            total_ms,
            m.tree.num_nodes(),
            m.tree.bytes_used(),
            a.out.display(),
            bt.len()
        );
    }
    Ok(())
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}
