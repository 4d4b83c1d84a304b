//! `gazegrasp demo --type pinch|power --out FILE`: records a demonstration on
//! its training object (see `gazegrasp_sim::demo`) and writes the `.ggd` file.
//! The committed `sim/demos/*.ggd` are this command's output.

use anyhow::{Context, anyhow};
use gazegrasp_core::grasp::GraspType;

/// Arguments of `gazegrasp demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Grasp type: pinch or power.
    #[arg(long = "type", value_name = "TYPE")]
    pub grasp_type: String,
    /// Output file.
    #[arg(long, value_name = "FILE")]
    pub out: std::path::PathBuf,
}

/// Runs the command.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let t = GraspType::from_name(&args.grasp_type)
        .ok_or_else(|| anyhow!("unknown grasp type {:?} (pinch or power)", args.grasp_type))?;
    let rec = gazegrasp_sim::demo::record(t)?;
    let bytes = gazegrasp_sim::demo::to_bytes(&rec)?;
    std::fs::write(&args.out, &bytes).with_context(|| format!("writing {}", args.out.display()))?;
    let links: Vec<&str> = rec.contacts.iter().map(|l| l.name()).collect();
    outln!(
        "{} demonstration on {}: {} cloud points, contacts [{}], judge: {}; wrote {} bytes to {}",
        t.name(),
        rec.header.object,
        rec.cloud.len(),
        links.join(", "),
        rec.reason,
        bytes.len(),
        args.out.display()
    );
    Ok(())
}
