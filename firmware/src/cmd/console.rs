//! `gazegrasp console`: the serial console on a simulated trial, over
//! stdin/stdout or a serial port.

use anyhow::{Context, anyhow};
use clap::Args;
use gazegrasp_firmware::console::session;
use gazegrasp_firmware::trial::learn_models;

use super::run::{RunArgs, parse_types, setup_from};

/// Arguments of `gazegrasp console`.
#[derive(Args, Debug, Clone)]
pub struct ConsoleArgs {
    /// Built-in scene name or scene file.
    #[arg(long, default_value = "mug1")]
    pub scene: String,
    /// Trial seed (`reset SEED` changes it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// View-selection strategy: nbv, random, full, single or safety_only.
    #[arg(long, default_value = "nbv")]
    pub strategy: String,
    /// View budget of the random strategy, `P1,P2`.
    #[arg(long)]
    pub budget: Option<String>,
    /// α, the collision-probability threshold.
    #[arg(long)]
    pub alpha: Option<f32>,
    /// β, the information-gain threshold of the safety phase.
    #[arg(long)]
    pub beta: Option<f32>,
    /// Grasp types: pinch, power or all.
    #[arg(long = "type", default_value = "all")]
    pub grasp_type: String,
    /// Camera noise: on or off.
    #[arg(long, default_value = "on")]
    pub noise: String,
    /// The projector's shadows: on or off (as `run --shadows`).
    #[arg(long, default_value = "off")]
    pub shadows: String,
    /// Keep the objects at their built poses.
    #[arg(long)]
    pub no_jitter: bool,
    /// Planner options, as `run --planner`.
    #[arg(long)]
    pub planner: Option<String>,
    /// Threads for the grasp planner, as `run --threads`.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Serve a serial port (e.g. /dev/ttyUSB0) instead of stdin/stdout.
    #[arg(long)]
    pub serial: Option<String>,
    /// Baud rate of the serial port.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// Runs `gazegrasp console`.
pub fn run(args: &ConsoleArgs) -> anyhow::Result<()> {
    let run_args = RunArgs {
        scene: args.scene.clone(),
        seed: args.seed,
        strategy: args.strategy.clone(),
        budget: args.budget.clone(),
        alpha: args.alpha,
        beta: args.beta,
        grasp_type: args.grasp_type.clone(),
        noise: args.noise.clone(),
        shadows: args.shadows.clone(),
        no_jitter: args.no_jitter,
        planner: args.planner.clone(),
        threads: args.threads,
        json: false,
    };
    let setup = setup_from(&run_args)?;
    let models = learn_models(&parse_types(&args.grasp_type)?)?;
    match &args.serial {
        None => {
            let stdin = std::io::stdin();
            let stdout = std::io::stdout();
            session(&setup, &models, &mut stdin.lock(), &mut stdout.lock())
        }
        Some(path) => {
            let port = serialport::new(path, args.baud)
                .timeout(std::time::Duration::from_millis(200))
                .open()
                .map_err(|e| anyhow!("opening serial port {path} at {} baud: {e}", args.baud))?;
            let mut reader = port
                .try_clone()
                .with_context(|| format!("cloning the handle of {path}"))?;
            let mut writer = port;
            session(&setup, &models, &mut reader, &mut writer)
        }
    }
}
