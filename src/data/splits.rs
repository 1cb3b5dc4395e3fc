//! Named train/test splits over objects (the paper's unseen-object protocol), read from
//! `configs/splits/unseen_objects.json` or a user file of the same shape.

use crate::data::labels::GraspLabel;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

const BUILTIN_SPLITS: &str = include_str!("../../configs/splits/unseen_objects.json");

/// A split file: split name → the object ids held out for testing.
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct SplitFile {
    /// What the splits are and where they come from.
    pub description: String,
    /// Split name → test object ids (catalogue ids).
    pub splits: BTreeMap<String, Vec<u32>>,
}

impl SplitFile {
    /// The project's unseen-object splits (`configs/splits/unseen_objects.json`).
    pub fn builtin() -> Self {
        serde_json::from_str(BUILTIN_SPLITS).expect("built-in split file is valid")
    }

    /// Reads a split file; errors name the file.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = crate::io::input::read_input_text(path, crate::io::input::MAX_TEXT_BYTES)
            .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "{}: expected {{\"description\": …, \"splits\": {{name: [object ids]}}}}: {e}",
                path.display()
            )
        })
    }

    /// Splits labels by the named split: (train, test), each in input order.
    pub fn apply<'a>(
        &self,
        name: &str,
        labels: &'a [GraspLabel],
    ) -> anyhow::Result<(Vec<&'a GraspLabel>, Vec<&'a GraspLabel>)> {
        let test = self.splits.get(name).ok_or_else(|| {
            anyhow::anyhow!(
                "unknown split '{name}': expected one of {:?}",
                self.splits.keys().collect::<Vec<_>>()
            )
        })?;
        Ok(labels.iter().partition(|l| !test.contains(&l.object.id)))
    }
}
