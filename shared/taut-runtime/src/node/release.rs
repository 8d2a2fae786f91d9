//! Removing what a prefix leaves in `/dev/shm` once nobody uses it.
//!
//! iceoryx2 removes a node's and its services' files when the node drops, but one file
//! per prefix stays: its global management segment (`<prefix>…node.<version>.global_mgmt`,
//! 16 bytes), a counter it opens for a moment while a node is created, to number the
//! node's id. Nothing removes it, so every prefix ever used left one behind.
//!
//! [`release_prefix`] removes it when no node of the prefix is alive any more (dead
//! nodes' files are cleaned first). It only ever touches the given prefix's files.
//! Racing a node that is being created at that moment is harmless: a node id is the
//! process id, the creation time in ns and that counter, so a counter that starts
//! again at 0 in a new segment never repeats an id, and the new node makes the segment
//! again.

use super::{iceoryx_config, NodeError};
use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;

/// What [`release_prefix`] found and did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Release {
    /// No node of the prefix was alive: its leftover file (if any) is removed.
    Removed,
    /// A node of the prefix is alive (or cannot be told apart from one): nothing removed.
    InUse,
}

/// Removes the prefix's global management segment if no node of the prefix is alive.
pub fn release_prefix(prefix: &str) -> Result<Release, NodeError> {
    let config = iceoryx_config(prefix)?;
    let mut in_use = false;
    let listed = Node::<ipc::Service>::list(&config, |state| {
        match state {
            // Its files go too; a failure (another process cleaning it) is no user.
            NodeState::Dead(view) => {
                let _ = view.try_remove_stale_resources();
            }
            NodeState::Alive(_) | NodeState::Inaccessible(_) | NodeState::Undefined(_) => {
                in_use = true
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        return Err(NodeError::Config(format!(
            "prefix `{prefix}`: cannot list its nodes: {e:?}"
        )));
    }
    if in_use {
        return Ok(Release::InUse);
    }
    #[allow(unsafe_code)]
    // SAFETY: iceoryx2 asks that no other process uses the prefix. None is alive (just
    // listed); one that starts now only re-creates the segment (see the module doc).
    let removed = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) };
    match removed {
        Ok(_) => Ok(Release::Removed),
        Err(e) => Err(NodeError::Config(format!(
            "prefix `{prefix}`: cannot remove its management segment: {e:?}"
        ))),
    }
}

/// Every prefix this process made a node on, for [`release_used`].
static USED: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

/// Notes that this process made a node on `prefix` (before making it: a node that
/// fails half-made may have left the file too).
pub(crate) fn note_used(prefix: &str) {
    let mut used = USED.lock().unwrap_or_else(|p| p.into_inner());
    if !used.iter().any(|p| p == prefix) {
        used.push(prefix.to_string());
    }
}

/// [`release_prefix`] for every prefix this process made a node on: called by a
/// program at its very end, once its nodes and every port (which keep a node alive
/// after its [`super::TautNode`] dropped) are gone. Failures are ignored: this is
/// tidying, and a prefix still in use is left alone anyway.
pub fn release_used() {
    let used = std::mem::take(&mut *USED.lock().unwrap_or_else(|p| p.into_inner()));
    for prefix in used {
        let _ = release_prefix(&prefix);
    }
}

/// Releases its prefix when dropped (the last field of a [`super::TautNode`]).
#[derive(Debug)]
pub(super) struct OnDrop(pub(super) String);

impl Drop for OnDrop {
    fn drop(&mut self) {
        let _ = release_prefix(&self.0);
    }
}
