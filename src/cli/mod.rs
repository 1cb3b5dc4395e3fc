//! The `dgrasp` command line: one subcommand per job.

mod bench;
mod data;
mod eval;
mod generate;
mod hand;
mod import_policy;
mod label_source;
mod labels;
mod merge;
mod pick_checkpoint;
mod progress;
mod report;
mod search;
mod synth_labels;
mod threads;
mod train_grasp;
mod view;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The parser of a count flag: whole numbers from `lo` to `hi` (clap's error names the flag and
/// the range when another is given; the flag's help states the same range).
fn count_in(lo: u64, hi: u64) -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::<usize>::new().range(lo..=hi)
}

/// dgrasp: dynamic grasp synthesis with a rapier simulation of the MANO hand.
#[derive(Parser, Debug)]
#[command(name = "dgrasp", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a grasping policy with PPO on a label file (default: the built-in demo labels).
    TrainGrasp(train_grasp::TrainGraspArgs),
    /// Fine-tune a grasping policy (`--from`) in episodes with a motion phase after the grasp.
    TrainMotion(train_grasp::TrainGraspArgs),
    /// Evaluate a trained policy with the grasp stability test (success, SimDist, contact ratio).
    Eval(eval::EvalArgs),
    /// Generate a motion dataset: K targets per label, each run as grasp + ψ and written as a
    /// sequence (episode npz, GraspXL layout) with an index; resumable, shardable.
    Generate(generate::GenerateArgs),
    /// Merge the JSON parts of a sharded evaluation (`eval --shard I/N`) into the unsharded
    /// report.
    Merge(merge::MergeArgs),
    /// Reports that reproduce the paper's tables (`table1`).
    #[command(subcommand)]
    Report(report::ReportCommand),
    /// Run and record one label's stability-test episode (default: the demo policy and labels).
    Rollout(eval::RolloutArgs),
    /// Render a recorded episode to PNG frames and a contact sheet (software, headless).
    Render(view::RenderArgs),
    /// Export a recorded episode as an animated glTF 2.0 binary (.glb).
    ExportGltf(view::ExportGltfArgs),
    /// Plot a training run's curves (metrics.csv) to a PNG.
    Plot(view::PlotArgs),
    /// Import a released raisimGymTorch policy (`full_N.pt`) as a policy directory.
    ImportPolicy(import_policy::ImportPolicyArgs),
    /// Make one checkpoint of a training run a policy directory (to evaluate, commit, resume).
    PickCheckpoint(pick_checkpoint::PickCheckpointArgs),
    /// Hand descriptions: import a URDF, show a description.
    #[command(subcommand)]
    Hand(hand::HandCommand),
    /// The reference data directory: what it holds and what is missing.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Label files: validate them.
    #[command(subcommand)]
    Labels(labels::LabelsCommand),
    /// The ceiling search: fit a label-tied base controller (close step, squeezes, wrist offset)
    /// per training label and per object by the cross-entropy method, scored by the stability
    /// test, and run it on the test labels.
    Search(search::SearchArgs),
    /// Synthesise demo grasp labels on primitive objects (kinematic, no physics).
    SynthLabels(synth_labels::SynthLabelsArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Runs the command line; returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::TrainGrasp(a) => train_grasp::run(a),
        Command::TrainMotion(a) => train_grasp::run_motion(a),
        Command::Eval(a) => eval::run(a),
        Command::Generate(a) => generate::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Report(c) => report::run(c),
        Command::Rollout(a) => eval::rollout(a),
        Command::Render(a) => view::render(a),
        Command::ExportGltf(a) => view::export_gltf(a),
        Command::Plot(a) => view::plot(a),
        Command::ImportPolicy(a) => import_policy::run(a),
        Command::PickCheckpoint(a) => pick_checkpoint::run(a),
        Command::Hand(c) => hand::run(c),
        Command::Data(c) => data::run(c),
        Command::Labels(c) => labels::run(c),
        Command::Search(a) => search::run(a),
        Command::SynthLabels(a) => synth_labels::run(a),
        Command::Bench(c) => bench::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
