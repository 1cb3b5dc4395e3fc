//! `dgrasp pick-checkpoint`: one checkpoint of a training run as a policy directory of its own
//! (the policy, the settings, the metrics up to it, a README saying how it was made; with
//! `--keep-checkpoint` the full checkpoint to resume from), named or chosen by the stability test (`--best`).

use crate::cli::threads::Threads;
use crate::run::best_checkpoint::{best, score_checkpoints, write_scores_csv};
use crate::run::entry_readme::write_entry_readme;
use crate::run::run_dir::pick_checkpoint;
use std::path::PathBuf;

/// File in the picked directory listing every checkpoint's success (`--best`).
const SCORES_FILE: &str = "checkpoint_success.csv";

/// Arguments of `dgrasp pick-checkpoint`.
#[derive(clap::Args, Debug)]
pub struct PickCheckpointArgs {
    /// The checkpoint: `RUN/checkpoints/iter_NNNNN.json` (or `latest.json`); with `--best`, the
    /// run directory.
    checkpoint: PathBuf,
    /// The new policy directory (must not hold a `policy.json`).
    #[arg(long)]
    out: PathBuf,
    /// Evaluate every numbered checkpoint of the run (a fresh run's start is `iter_00000.json`)
    /// with the stability test on the run's own training labels and pick the one that held most
    /// (the later on ties); their figures go to `OUT/checkpoint_success.csv`.
    #[arg(long)]
    best: bool,
    /// With `--best`: also evaluate each checkpoint on this label file's labels of the run's
    /// object (a path, or a short name such as `dexycb_test_labels`), for the CSV only.
    #[arg(long)]
    test_labels: Option<PathBuf>,
    /// Reference data directory for `--test-labels` given by short name (default DGRASP_DATA
    /// or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
    #[command(flatten)]
    threads: Threads,
    /// Also keep the full checkpoint (optimiser state and generators, about three times the
    /// networks) so that `train-grasp --resume OUT` continues the run bit for bit; without it
    /// OUT holds the networks only, which is what eval, generate and `train-grasp --from OUT`
    /// need.
    #[arg(long)]
    keep_checkpoint: bool,
}

/// Runs `dgrasp pick-checkpoint`.
pub fn run(a: PickCheckpointArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.best || a.test_labels.is_none(),
        "--test-labels is for --best (the figures of every checkpoint)"
    );
    let (checkpoint, scores) = if a.best {
        let test = a
            .test_labels
            .as_deref()
            .map(|t| {
                let data = a.data.clone().or_else(crate::data::default_data_dir);
                crate::run::labels::label_file(Some(t), data.as_deref())
            })
            .transpose()?;
        let threads = a.threads.count()?;
        let scores = score_checkpoints(&a.checkpoint, test.as_deref(), threads, &mut |i, n| {
            eprintln!("checkpoint {}/{n}", i + 1)
        })?;
        for s in &scores {
            eprintln!(
                "iteration {:>5}: train success {:.3}{}",
                s.iteration,
                s.train_success,
                s.test_success
                    .map_or(String::new(), |t| format!(", test success {t:.3}"))
            );
        }
        let chosen = best(&scores)
            .expect("score_checkpoints finds at least one")
            .path
            .clone();
        (chosen, Some(scores))
    } else {
        (a.checkpoint.clone(), None)
    };
    let picked = pick_checkpoint(&checkpoint, &a.out, a.keep_checkpoint)?;
    if let Some(scores) = &scores {
        write_scores_csv(&a.out.join(SCORES_FILE), scores)?;
    }
    let command: Vec<String> = std::env::args().collect();
    write_entry_readme(&a.out, &picked, scores.as_deref(), &command)?;
    let continue_with = if picked.kept_checkpoint {
        "train-grasp --resume"
    } else {
        "train-grasp --recipe reference --from"
    };
    eprintln!(
        "{}: the policy after iteration {} of {} (eval --policy {0}; {continue_with} {0} \
         continues from it; README.md says how it was made)",
        a.out.display(),
        picked.iteration,
        checkpoint.display()
    );
    Ok(())
}
