//! The README that `pick-checkpoint` writes into the policy directory it makes: what the entry
//! is (object, label file, iteration, environment steps), the commands that trained and picked
//! it, every scored checkpoint's success (`--best`), and how to evaluate and continue it.

use crate::io::atomic::write_atomic;
use crate::io::json::file_fingerprint;
use crate::run::best_checkpoint::CheckpointScore;
use crate::run::run_dir::{Picked, RunInputs};
use std::path::Path;

/// What an entry's README states.
#[derive(Clone, Debug)]
pub struct EntryFacts<'a> {
    /// The policy directory made.
    pub out: &'a Path,
    /// The run it was picked from.
    pub run: &'a Path,
    /// Training iterations done at the picked checkpoint.
    pub iteration: usize,
    /// Environment steps trained on up to it.
    pub env_steps: u64,
    /// The run's inputs (label file, object, the command that started it).
    pub inputs: &'a RunInputs,
    /// The label file as a command should name it (a short name where the data directory has
    /// it, else its path).
    pub labels: &'a str,
    /// Every scored checkpoint, with `--best`.
    pub scores: Option<&'a [CheckpointScore]>,
    /// The `pick-checkpoint` command line.
    pub pick_command: &'a [String],
    /// The full checkpoint is kept beside the networks (`--keep-checkpoint`).
    pub kept_checkpoint: bool,
}

/// A command line as one shell line: the program as `dgrasp`, arguments quoted where the shell
/// would split or expand them.
fn shell_line(argv: &[String]) -> String {
    let quote = |a: &String| {
        let plain = !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=,:@+%".contains(c));
        if plain {
            a.clone()
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    std::iter::once("dgrasp".to_string())
        .chain(argv.iter().skip(1).map(quote))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The README text (Markdown).
pub fn entry_readme(f: &EntryFacts) -> String {
    let object = f.inputs.object.map(|id| {
        crate::data::objects::dexycb_catalogue()
            .into_iter()
            .find(|o| o.id == id)
            .map_or(format!("object {id}"), |o| {
                format!("{} (object {id})", o.name)
            })
    });
    let labels = f.labels;
    let mut text = format!(
        "# Grasp policy: {} on `{labels}`\n\n",
        object
            .as_deref()
            .unwrap_or("every object of the label file")
    );
    text += &format!(
        "Checkpoint {} of the run `{}` ({:.2} M environment steps), made a policy directory of its \
         own by\n\n    {}\n\n",
        f.iteration,
        f.run.display(),
        f.env_steps as f64 / 1e6,
        shell_line(f.pick_command)
    );
    if !f.inputs.command.is_empty() {
        text += &format!(
            "The run was started with\n\n    {}\n\n",
            shell_line(&f.inputs.command)
        );
    }
    if let Some(scores) = f.scores {
        text += "Every checkpoint's stability-test success (the one that held most training \
                 labels is this entry, the later on ties; `checkpoint_success.csv`):\n\n\
                 | iteration | M env. steps | train | test |\n| --- | --- | --- | --- |\n";
        for s in scores {
            text += &format!(
                "| {} | {:.2} | {:.3} | {} |\n",
                s.iteration,
                s.env_steps as f64 / 1e6,
                s.train_success,
                s.test_success
                    .map_or("–".to_string(), |t| format!("{t:.3}"))
            );
        }
        text += "\n";
    }
    let only = f
        .inputs
        .object
        .map_or(String::new(), |id| format!(" --object {id}"));
    let (holds, go_on) = if f.kept_checkpoint {
        (
            "`policy.json` names `checkpoints/latest.json`, the full checkpoint (networks, \
             optimiser, generators)",
            format!(
                "dgrasp train-grasp --resume {} --iterations N",
                f.out.display()
            ),
        )
    } else {
        (
            "`policy.json` holds the networks (no optimiser state: a new run starts from them)",
            format!(
                "dgrasp train-grasp --recipe reference --from {} --labels {}{only} --iterations N --out NEW",
                f.out.display(),
                f.labels
            ),
        )
    };
    text += &format!(
        "{holds}, and `config.json` holds the settings it evaluates with. Evaluate and \
         continue with\n\n    dgrasp eval --policy {out} --labels {labels}{only}\n    \
         {go_on}\n",
        out = f.out.display()
    );
    text
}

/// The run's label file as a command names it: its short name (`dexycb_train_labels`) where the
/// data directory (the run's, else `DGRASP_DATA` or `../shared/data`) holds a file of that name
/// with the same bytes, else its recorded path.
fn label_argument(inputs: &RunInputs) -> String {
    let recorded = inputs.labels.display().to_string();
    let Some(stem) = inputs.labels.file_stem().map(Path::new) else {
        return recorded;
    };
    let data = inputs.data.clone().or_else(crate::data::default_data_dir);
    let found = crate::data::data_dir::resolve_label_file(stem, data.as_deref());
    let same = |p: &Path| match (file_fingerprint(p), file_fingerprint(&inputs.labels)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    match found {
        Ok(p) if same(&p) => stem.display().to_string(),
        _ => recorded,
    }
}

/// Writes `out/README.md` for the entry [`crate::run::run_dir::pick_checkpoint`] made
/// (`picked`), with the scores of `--best` and the command line that picked it.
pub fn write_entry_readme(
    out: &Path,
    picked: &Picked,
    scores: Option<&[CheckpointScore]>,
    pick_command: &[String],
) -> anyhow::Result<()> {
    let text = entry_readme(&EntryFacts {
        out,
        run: &picked.run,
        iteration: picked.iteration,
        env_steps: picked.env_steps,
        inputs: &picked.inputs,
        labels: &label_argument(&picked.inputs),
        scores,
        pick_command,
        kept_checkpoint: picked.kept_checkpoint,
    });
    write_atomic(&out.join("README.md"), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn the_readme_states_the_pick_the_commands_and_every_score() {
        let inputs = RunInputs {
            labels: PathBuf::from("/data/labels/dexycb_train_labels.npz"),
            object: Some(2),
            data: None,
            objects: None,
            command: ["/tmp/bin", "train-grasp", "--set", "a=b c"]
                .map(String::from)
                .to_vec(),
            labels_fingerprint: None,
        };
        let scores = [
            CheckpointScore {
                iteration: 0,
                path: PathBuf::from("iter_00000.json"),
                env_steps: 0,
                train_success: 0.25,
                test_success: None,
            },
            CheckpointScore {
                iteration: 5,
                path: PathBuf::from("iter_00005.json"),
                env_steps: 75_000,
                train_success: 0.5,
                test_success: Some(1.0 / 3.0),
            },
        ];
        let pick = [
            "dgrasp",
            "pick-checkpoint",
            "runs/x",
            "--best",
            "--out",
            "z/e",
        ]
        .map(String::from)
        .to_vec();
        let facts = EntryFacts {
            out: Path::new("z/e"),
            run: Path::new("runs/x"),
            iteration: 5,
            env_steps: 75_000,
            inputs: &inputs,
            labels: "dexycb_train_labels",
            scores: Some(&scores),
            pick_command: &pick,
            kept_checkpoint: true,
        };
        let text = entry_readme(&facts);
        assert!(text
            .starts_with("# Grasp policy: 003_cracker_box (object 2) on `dexycb_train_labels`\n"));
        assert!(text.contains("Checkpoint 5 of the run `runs/x` (0.07 M environment steps)"));
        assert!(text.contains("    dgrasp pick-checkpoint runs/x --best --out z/e\n"));
        assert!(text.contains("    dgrasp train-grasp --set 'a=b c'\n"));
        assert!(text.contains("| 0 | 0.00 | 0.250 | – |\n| 5 | 0.07 | 0.500 | 0.333 |\n"));
        assert!(
            text.contains("    dgrasp eval --policy z/e --labels dexycb_train_labels --object 2\n")
        );
        assert!(text.contains("    dgrasp train-grasp --resume z/e --iterations N\n"));
        let light = entry_readme(&EntryFacts {
            kept_checkpoint: false,
            scores: None,
            ..facts
        });
        assert!(light.contains(
            "    dgrasp train-grasp --recipe reference --from z/e --labels dexycb_train_labels --object 2 \
             --iterations N --out NEW\n"
        ));
        assert!(!light.contains("--resume"));
    }
}
