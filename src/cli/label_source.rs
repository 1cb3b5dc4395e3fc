//! The options that say which labels a command reads, shared by `train-grasp`, `eval` and
//! `generate`: the label file, the data directory it and the meshes are found in, extra objects
//! and one object's selection.

use std::path::PathBuf;

/// Which labels to read and where their objects' meshes are.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct LabelSource {
    /// Label file (npz or pkl), or a label file of the data directory by its short name
    /// (`dexycb_test_labels`, `contact_opt_test`; `dgrasp data check` lists them); default: the
    /// built-in demo set.
    #[arg(long)]
    pub labels: Option<PathBuf>,
    /// Reference data directory (meshes, short-named label and target files; default
    /// DGRASP_DATA or ../shared/data).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// A JSON file of extra objects the labels may refer to (`{"objects": [{id, name, mass,
    /// collision, dims, mesh}]}`, e.g. one's own OBJ meshes; as for `labels check`).
    #[arg(long)]
    pub objects: Option<PathBuf>,
    /// Only the labels of this object id (one the label file uses; another is refused).
    #[arg(long)]
    pub object: Option<u32>,
}

impl LabelSource {
    /// The data directory: `--data`, else DGRASP_DATA or ../shared/data when present.
    pub fn data_dir(&self) -> Option<PathBuf> {
        self.data.clone().or_else(crate::data::default_data_dir)
    }

    /// The label file: `--labels` as a path or a short name of the data directory, default the
    /// built-in demo labels.
    pub fn label_file(&self) -> anyhow::Result<PathBuf> {
        crate::run::labels::label_file(self.labels.as_deref(), self.data_dir().as_deref())
    }
}
