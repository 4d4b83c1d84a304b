//! `gazegrasp`: the active-vision grasp controller on the simulator (default) or
//! the hardware drivers.
#![deny(unsafe_code)]

mod cmd;

use clap::{Parser, Subcommand};

/// Active vision for dexterous grasping of novel objects.
#[derive(Parser, Debug)]
#[command(name = "gazegrasp", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Record a grasp demonstration on its training object (.ggd file).
    Demo(cmd::demo::DemoArgs),
    /// Render a built-in scene into a scan directory (depth.png, camera.json, points.ply).
    Scan(cmd::scan::ScanArgs),
    /// Integrate scan directories into an occupancy octree and write it as OctoMap .bt.
    Map(cmd::map::MapArgs),
    /// List the built-in scenes (the paper's 14 objects) with their sizes.
    Scenes(cmd::scenes::ScenesArgs),
    /// Render views of Ξ of a simulated scene and write the object cloud Γ (PLY).
    Cloud(cmd::cloud::CloudArgs),
    /// Benchmarks of the core's stages.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand, Debug)]
enum BenchWhat {
    /// Occupancy-map integration of the box-on-table scan: projective vs ray cast vs OctoMap.
    Map(cmd::bench::BenchMapArgs),
    /// Back-projection, segmentation, merge and features for one 640×480 frame.
    Perception {
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        None => {
            println!("gazegrasp: no command given; see --help");
            Ok(())
        }
        Some(c) => match c {
            Command::Demo(a) => cmd::demo::run(&a),
            Command::Scan(a) => cmd::scan::run(&a),
            Command::Map(a) => cmd::map::run(&a),
            Command::Scenes(a) => cmd::scenes::run(&a),
            Command::Cloud(a) => cmd::cloud::run(&a),
            Command::Bench { what } => match what {
                BenchWhat::Map(a) => cmd::bench::run_map(&a),
                BenchWhat::Perception { runs, json } => cmd::bench_perception::run(runs, json),
            },
        },
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
