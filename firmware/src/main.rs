//! `gazegrasp`: the active-vision grasp controller on the simulator (default) or
//! the hardware drivers.
#![deny(unsafe_code)]

/// `println!` for the commands' output, without its panic when stdout is
/// closed: see [`out_line`].
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::out_line(format_args!($($t)*))
    };
}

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
    /// Run one complete grasp trial on the simulator (the default command).
    Run(cmd::run::RunArgs),
    /// The serial console: step the controller line by line (stdin/stdout or --serial).
    Console(cmd::console::ConsoleArgs),
    /// Record a grasp demonstration on its training object (.ggd file).
    Demo(cmd::demo::DemoArgs),
    /// Build Γ from views, plan grasps, judge the best on the true geometry.
    Grasp(cmd::grasp::GraspArgs),
    /// Render a built-in scene into a scan directory (depth.png, camera.json, points.ply).
    Scan(cmd::scan::ScanArgs),
    /// Integrate scan directories into an occupancy octree and write it as OctoMap .bt.
    Map(cmd::map::MapArgs),
    /// List the built-in scenes (the paper's 14 objects) with their sizes.
    Scenes(cmd::scenes::ScenesArgs),
    /// Render views of Ξ of a simulated scene and write the object cloud Γ (PLY).
    Cloud(cmd::cloud::CloudArgs),
    /// Evaluate strategies over objects × trials (Table I, Fig. 8); sweep α and β.
    Eval(cmd::eval::EvalArgs),
    /// Pair two evaluations trial by trial: gained and lost trials, verdicts, the gap's change.
    Compare(cmd::compare::CompareArgs),
    /// The hardware path: a trial on the Carmine and DLR/HIT II drivers
    /// (feature `hw`).
    #[cfg(feature = "hw")]
    Hw {
        #[command(subcommand)]
        what: cmd::hw::HwCommand,
    },
    /// Benchmarks of the core's stages.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand, Debug)]
enum BenchWhat {
    /// One view-selection decision over Ξ after three views, and a whole trial.
    Nbv(cmd::bench_nbv::BenchNbvArgs),
    /// Grasp planning: ≥ 300 ranked candidates on a 20 000-point cloud.
    Grasp {
        /// Repetitions (the median is reported).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Print JSON lines instead of text.
        #[arg(long)]
        json: bool,
        /// Back-of-surface test reach, m (the planner's `back_reach`, whose
        /// default this is; 0 = off).
        #[arg(long, default_value_t = 0.1)]
        back_reach: f32,
        /// Settle penetrating fingers on the cloud (the planner's `settle_fingers`).
        #[arg(long)]
        settle: bool,
        /// Re-seat invalid candidates: back off, close to contact (the planner's `seat_hand`).
        #[arg(long)]
        seat: bool,
        /// Judge touching per finger (the planner's `touch_fingers`).
        #[arg(long)]
        touch_fingers: bool,
        /// Threads for the plan's stages (default: every core; the plans are the same).
        #[arg(long)]
        threads: Option<usize>,
        /// Stage two goes on until the output fills with valid candidates or N have been through it (the planner's `stage2_fill`; 0 = the best tenth only).
        #[arg(long, default_value_t = 0)]
        fill: usize,
        /// Turn off the repair tier (the planner's `repair`, on by default: invalid candidates seated, ranked after the rest).
        #[arg(long)]
        no_repair: bool,
    },
    /// Occupancy-map integration of the box-on-table scan: projective vs ray cast vs OctoMap.
    Map(cmd::bench::BenchMapArgs),
    /// Back-projection, segmentation, merge and features for one 640×480 frame.
    Perception {
        /// Built-in scene to render from head(Ξ), or `analytic`.
        #[arg(long, default_value = "mug1")]
        scene: String,
        /// Repetitions (the median and minimum are reported).
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Writes one line to stdout. When the reader has gone (`gazegrasp run --json
/// | head`), the process ends quietly with success, as Unix filters do,
/// instead of panicking the way `println!` does; any other write error ends
/// it with a message and failure.
fn out_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.write_all(b"\n")) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing to stdout: {e}");
        std::process::exit(1);
    }
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        None => cmd::run::run(&cmd::run::RunArgs::default()),
        Some(c) => match c {
            Command::Run(a) => cmd::run::run(&a),
            Command::Console(a) => cmd::console::run(&a),
            Command::Demo(a) => cmd::demo::run(&a),
            Command::Grasp(a) => cmd::grasp::run(&a),
            Command::Scan(a) => cmd::scan::run(&a),
            Command::Map(a) => cmd::map::run(&a),
            Command::Scenes(a) => cmd::scenes::run(&a),
            Command::Cloud(a) => cmd::cloud::run(&a),
            Command::Eval(a) => cmd::eval::run(&a),
            Command::Compare(a) => cmd::compare::run(&a),
            #[cfg(feature = "hw")]
            Command::Hw { what } => cmd::hw::run(&what),
            Command::Bench { what } => match what {
                BenchWhat::Nbv(a) => cmd::bench_nbv::run(&a),
                BenchWhat::Map(a) => cmd::bench::run_map(&a),
                BenchWhat::Perception { scene, runs, json } => {
                    cmd::bench_perception::run(&scene, runs, json)
                }
                BenchWhat::Grasp {
                    runs,
                    json,
                    back_reach,
                    settle,
                    seat,
                    touch_fingers,
                    threads,
                    fill,
                    no_repair,
                } => cmd::bench_grasp::run(
                    runs,
                    json,
                    cmd::bench_grasp::Options {
                        back_reach,
                        settle,
                        seat,
                        touch_fingers,
                        threads: threads.unwrap_or_else(|| {
                            gazegrasp_sim::threads::Threads::available().count()
                        }),
                        stage2_fill: fill,
                        no_repair,
                    },
                ),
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
