//! Which labels a run or an evaluation uses: a label file (default: the built-in demo set),
//! optionally one object's labels, each with its index in the file.

use crate::data::labels::{GraspLabel, LabelSet};
use crate::data::objects::Catalogue;
use std::path::Path;

/// Built-in demo labels (the README's main job trains and evaluates on them).
pub const DEMO_LABELS: &str = "assets/labels/demo_labels.npz";

/// The label file a `--labels` argument names: a path, or a short name looked up in the data
/// directory ([`crate::data::data_dir::resolve_label_file`]); the built-in demo labels when none
/// is given.
pub fn label_file(arg: Option<&Path>, data: Option<&Path>) -> anyhow::Result<std::path::PathBuf> {
    match arg {
        Some(l) => crate::data::data_dir::resolve_label_file(l, data),
        None => Ok(std::path::PathBuf::from(DEMO_LABELS)),
    }
}

/// The object catalogue labels are resolved in: the built-in objects, plus those of a user
/// objects file (`--objects`, e.g. OBJ meshes of one's own) when given.
pub fn catalogue(objects: Option<&Path>) -> anyhow::Result<Catalogue> {
    match objects {
        Some(f) => Catalogue::builtin().with_user_file(f),
        None => Ok(Catalogue::builtin()),
    }
}

/// Loads the labels of a run (optionally one object), objects resolved in [`catalogue`].
pub fn load_labels(
    path: &Path,
    object: Option<u32>,
    objects: Option<&Path>,
) -> anyhow::Result<Vec<GraspLabel>> {
    Ok(load_labels_indexed(path, object, objects)?.1)
}

/// As [`load_labels`], with each label's index in the file.
pub fn load_labels_indexed(
    path: &Path,
    object: Option<u32>,
    objects: Option<&Path>,
) -> anyhow::Result<(Vec<usize>, Vec<GraspLabel>)> {
    let set = LabelSet::load_with(path, &catalogue(objects)?)?;
    let (index, labels): (Vec<usize>, Vec<GraspLabel>) = set
        .labels
        .into_iter()
        .enumerate()
        .filter(|(_, l)| object.is_none_or(|o| l.object.id == o))
        .unzip();
    anyhow::ensure!(
        !labels.is_empty(),
        "{}: no labels{}",
        path.display(),
        object.map_or(String::new(), |o| format!(" for object {o}"))
    );
    Ok((index, labels))
}

/// As [`load_labels_indexed`], narrowed to the one label with index `label` in the file when
/// given (an error names the file's label range when there is none).
pub fn load_label_selection(
    path: &Path,
    object: Option<u32>,
    label: Option<usize>,
    objects: Option<&Path>,
) -> anyhow::Result<(Vec<usize>, Vec<GraspLabel>)> {
    let (mut file_index, mut labels) = load_labels_indexed(path, object, objects)?;
    if let Some(want) = label {
        let k = file_index.iter().position(|&i| i == want).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: no label {want}{} (the file has labels 0..{})",
                path.display(),
                object.map_or(String::new(), |o| format!(" of object {o}")),
                file_index.last().map_or(0, |l| l + 1)
            )
        })?;
        file_index = vec![file_index[k]];
        labels = vec![labels.swap_remove(k)];
    }
    Ok((file_index, labels))
}
