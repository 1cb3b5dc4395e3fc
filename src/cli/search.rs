//! `dgrasp search`: the ceiling search of one object's training labels — a label-tied base
//! controller fitted by the cross-entropy method in the simulator, per label and per object,
//! scored by the stability test, then run on the test labels ([`crate::run::search`]).

use crate::cli::label_source::LabelSource;
use crate::cli::threads::Threads;
use crate::run::search::{search, SearchRequest};
use std::path::PathBuf;

/// Arguments of `dgrasp search`.
#[derive(clap::Args, Debug)]
pub struct SearchArgs {
    #[command(flatten)]
    source: LabelSource,
    /// Test label file (path or short name) the fitted controllers are also run on.
    #[arg(long)]
    test_labels: Option<PathBuf>,
    /// Candidates per generation (per label in the per-label search; 2 to 10,000).
    #[arg(long, default_value_t = 16, value_parser = crate::cli::count_in(2, 10000))]
    population: usize,
    /// Candidates the search's mean and spread are refitted to (1 to `--population`).
    #[arg(long, default_value_t = 4, value_parser = crate::cli::count_in(1, 10000))]
    elite: usize,
    /// Generations of each label's own search (stops once every label holds; 0 to 10,000).
    #[arg(long, default_value_t = 6, value_parser = crate::cli::count_in(0, 10000))]
    label_generations: usize,
    /// Generations of the one controller for all the object's training labels (0: none; 0 to 10,000).
    #[arg(long, default_value_t = 6, value_parser = crate::cli::count_in(0, 10000))]
    object_generations: usize,
    /// Seed of the search's samples (any 64-bit whole number).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    threads: Threads,
    /// A train-grasp config (JSON, as `train-grasp --config`) whose settings the episodes run
    /// with; its base controller (`task.base_residual.base`) is the search's start, as in a
    /// `train-grasp` run's own search (e.g. `configs/train-grasp-label-search.json`); it searches
    /// with the config's `mesh_collision` only (`base_search.colliders` is `train-grasp`'s choice
    /// between searches). Default: the built-in settings, starting from the expert that closes at
    /// step 35 with 0.15 rad.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a setting of the config, e.g. `--set task.expert_approach_fingers=flat`
    /// (the search's approach fingers) or `--set sim.contact.natural_frequency=40`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Write the report (every label's best controller, the per-object one, the scores) here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Record every training label's episode under its best controller into this directory
    /// (`episode_NNNN.npz`, for `render` and `export-gltf`).
    #[arg(long)]
    record: Option<PathBuf>,
}

/// Runs `dgrasp search`.
pub fn run(a: SearchArgs) -> anyhow::Result<()> {
    let object = a.source.object.ok_or_else(|| {
        anyhow::anyhow!("--object: the search runs on one object's labels; give its id")
    })?;
    let data = a.source.data_dir();
    let test_labels = match &a.test_labels {
        Some(t) => Some(crate::run::labels::label_file(Some(t), data.as_deref())?),
        None => None,
    };
    let req = SearchRequest {
        train_labels: a.source.label_file()?,
        test_labels,
        data,
        objects: a.source.objects.clone(),
        object,
        config: a.config,
        sets: a.sets,
        threads: a.threads.count()?,
        seed: a.seed,
        population: a.population,
        elite: a.elite,
        label_generations: a.label_generations,
        object_generations: a.object_generations,
        record: a.record,
    };
    let report = search(&req, &mut |line| eprintln!("{line}"))?;
    let fmt = |s: &Option<crate::run::search::SetScore>| {
        s.as_ref().map_or("–".to_string(), |s| {
            format!("{:.3} ({}/{})", s.success, s.held, s.labels)
        })
    };
    println!("object {object}");
    println!(
        "  start controller: train {}, test {}",
        fmt(&Some(report.start_train.clone())),
        fmt(&report.start_test)
    );
    println!(
        "  per label (ceiling): {:.3} of {} training labels, {:.2} M env steps, {:.0} s",
        report.ceiling,
        report.per_label.len(),
        report.per_label_env_steps as f64 * 1e-6,
        report.per_label_seconds
    );
    println!(
        "  per object: train {}, test {}, {:.2} M env steps, {:.0} s",
        fmt(&report.object_train),
        fmt(&report.object_test),
        report.object_env_steps as f64 * 1e-6,
        report.object_seconds
    );
    println!(
        "  nearest held training label's controller: test {}",
        fmt(&report.nearest_label_test)
    );
    println!(
        "  leave one out (training labels served from the others): nearest {}, nearest held {}",
        fmt(&Some(report.leave_one_out_nearest.clone())),
        fmt(&Some(report.leave_one_out_nearest_held.clone()))
    );
    if let Some(path) = &a.json {
        crate::io::json::write_json_atomic(path, &report)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
