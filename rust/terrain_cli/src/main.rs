//! `terrain_nav`: the offline front end.

mod sim;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "terrain_nav", version, about = "Teach a robot which ground it may drive on")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a stereo drive: writes <out>/<name>.bag and <out>/<name>_truth/.
    Sim(sim::SimArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Sim(args) => sim::run(args),
    }
}
