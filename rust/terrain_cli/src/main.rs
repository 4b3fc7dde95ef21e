//! `terrain_nav`: the offline front end.

mod bag_image;
mod convert_weights;
mod geometry;
mod learn;
mod progress;
mod run_bag;
mod sim;
mod suggest;
mod train_paper;
mod yardstick;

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
    /// Convert the PyPI EfficientNet-Lite0 checkpoint (legacy .pth) to the project's weights.
    ConvertWeights(convert_weights::ConvertArgs),
    /// Train the terrain head from images and stroke masks.
    Train(learn::TrainArgs),
    /// Label images: a class-id PNG and the red/green overlay per image.
    Classify(learn::ClassifyArgs),
    /// Accuracy and IoU against truth masks; optionally the learning curve (CSV + PNG).
    Eval(learn::EvalArgs),
    /// Where to paint next: the regions of the images the model has never seen the like of
    /// or is least sure of, ranked; <name>_suggest.png with them boxed.
    Suggest(suggest::SuggestArgs),
    /// Train the paper's ConvNet (§3.1) on an ImageNet-style folder; resumable.
    TrainPaper(train_paper::TrainPaperArgs),
    /// Distil the shipped ImageNet backbone into the paper's ConvNet on unlabelled frames.
    Distil(train_paper::DistilArgs),
    /// The stroke protocol on real frames with truth: budgets × seeds, against the
    /// colour-texture baseline in the same run; tables, CSV, learning curve, overlays.
    Yardstick(yardstick::YardstickArgs),
    /// The geometry yardstick on real stereo pairs: ground plane, road and raised points,
    /// depth coverage, for each matcher and plane method.
    Geometry(geometry::GeometryArgs),
    /// Truth polygons (NAME.truth) to class-id masks and overlays.
    Truth(yardstick::TruthArgs),
    /// The whole graph in one process on a bag, without a roscore: cost maps, path, overlay,
    /// summary.
    Run(run_bag::RunArgs),
}

fn main() -> anyhow::Result<()> {
    terrain_core::allocator::keep_freed_buffers();
    match Cli::parse().command {
        Command::Sim(args) => sim::run(args),
        Command::ConvertWeights(args) => convert_weights::run(args),
        Command::Train(args) => learn::train(args),
        Command::Classify(args) => learn::classify_cmd(args),
        Command::Eval(args) => learn::eval(args),
        Command::Suggest(args) => suggest::run(args),
        Command::TrainPaper(args) => train_paper::train_paper(args),
        Command::Distil(args) => train_paper::run_distil(args),
        Command::Yardstick(args) => yardstick::run(args),
        Command::Truth(args) => yardstick::truth_cmd(args),
        Command::Geometry(args) => geometry::run(args),
        Command::Run(args) => run_bag::run(args),
    }
}
