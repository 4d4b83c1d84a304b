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
    /// Render a built-in scene into a scan directory (depth.png, camera.json, points.ply).
    Scan(cmd::scan::ScanArgs),
    /// Integrate scan directories into an occupancy octree and write it as OctoMap .bt.
    Map(cmd::map::MapArgs),
    /// Benchmarks (`bench map`: the occupancy-map integrators against OctoMap's figures).
    Bench(cmd::bench::BenchArgs),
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
            Command::Scan(a) => cmd::scan::run(&a),
            Command::Map(a) => cmd::map::run(&a),
            Command::Bench(a) => cmd::bench::run(&a),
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
