//! What a policy file's metadata tells whoever plays it — its feature layout and whether
//! it plays behind SmartSimple's action filter — read by the loader and written by the
//! trainer's exporter, and carried by every [`crate::Seat`].

use anyhow::{anyhow, bail};
use features::{Layout, LAYOUT_KEY};

/// The ONNX metadata key by which a policy file asks for an action filter, and the value
/// naming the one there is: SmartSimple's, blocking definitely suicidal actions
/// ([`agents::safety::block_suicidal`]). A policy trained behind the filter must
/// play behind it.
pub const ACTION_FILTER_KEY: &str = "pommerman.action_filter";
/// The value of [`ACTION_FILTER_KEY`] for SmartSimple's filter.
pub const SUICIDAL_FILTER: &str = "suicidal";

/// What a policy file's metadata tells whoever plays it: the one reading and writing of
/// [`LAYOUT_KEY`] and [`ACTION_FILTER_KEY`], for the loader here and the trainer's writer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Meta {
    /// The feature layout of its input rows (a file without [`LAYOUT_KEY`] is
    /// [`Layout::Board`]).
    pub layout: Layout,
    /// It was trained behind SmartSimple's action filter and must play behind it.
    pub action_filter: bool,
}

impl Meta {
    /// Reads the keys through `get` (a key's value, if the file has it); an unknown layout
    /// or filter is an error naming the key.
    pub fn read(
        mut get: impl FnMut(&str) -> anyhow::Result<Option<String>>,
    ) -> anyhow::Result<Meta> {
        let action_filter = match get(ACTION_FILTER_KEY)?.as_deref() {
            None => false,
            Some(SUICIDAL_FILTER) => true,
            Some(other) => bail!(
                "metadata {ACTION_FILTER_KEY} is {other:?}; the filter there is '{SUICIDAL_FILTER}'"
            ),
        };
        let layout = match get(LAYOUT_KEY)? {
            None => Layout::Board,
            Some(name) => {
                Layout::from_name(&name).map_err(|e| anyhow!("metadata {LAYOUT_KEY}: {e}"))?
            }
        };
        Ok(Meta {
            layout,
            action_filter,
        })
    }

    /// The (key, value) pairs a file of this policy carries; the layout is always written.
    pub fn entries(&self) -> Vec<(&'static str, &'static str)> {
        let mut entries = vec![(LAYOUT_KEY, self.layout.name())];
        if self.action_filter {
            entries.push((ACTION_FILTER_KEY, SUICIDAL_FILTER));
        }
        entries
    }
}
