//! The iceoryx2 settings of a node: its config per prefix, its signal mode, and the
//! hint when iceoryx2's folder is not writable.

use super::NodeError;
use iceoryx2::prelude::*;

pub(super) fn signal_mode(on: bool) -> SignalHandlingMode {
    if on {
        SignalHandlingMode::HandleTerminationRequests
    } else {
        SignalHandlingMode::Disabled
    }
}

/// Why iceoryx2 may have failed to make a node: its folder (`/tmp/iceoryx2` by default)
/// exists but this user may not write into it, typically because a run as another user
/// (root) made it first. Empty when the folder is fine or absent.
pub(super) fn folder_hint(root: &std::path::Path) -> String {
    use rustix::fs::{access, Access};
    match access(root, Access::WRITE_OK | Access::EXEC_OK) {
        Err(rustix::io::Errno::ACCESS | rustix::io::Errno::PERM) => {
            let owner = std::fs::metadata(root)
                .map(|m| {
                    use std::os::unix::fs::MetadataExt;
                    format!(" (it belongs to uid {})", m.uid())
                })
                .unwrap_or_default();
            format!(
                "; iceoryx2's folder {} is not writable by this user{owner}: a run as another user made it. With no taut running, remove it (it is made again) or run as that user",
                root.display()
            )
        }
        _ => String::new(),
    }
}

/// iceoryx2's config for one prefix: its own file prefix, so every resource (nodes,
/// services, shared memory) of one taut prefix is separate from every other's. Built
/// from the defaults, so no config file is looked up and nothing warns about one.
pub fn iceoryx_config(prefix: &str) -> Result<Config, NodeError> {
    let mut config = Config::default();
    let file_prefix = format!("taut_{prefix}_");
    config.global.prefix = FileName::new(file_prefix.as_bytes())
        .map_err(|e| NodeError::Config(format!("prefix `{prefix}`: {e:?}")))?;
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    Ok(config)
}
