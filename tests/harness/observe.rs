//! Watching a running process set: our own iceoryx2 node on its prefix reads every
//! heartbeat.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use taut::msg::{Health, NodeState};
use taut::node::{NodeBuilder, Subscriber, TautNode};
use taut::topics;

/// Our own node on the run's prefix: reads every heartbeat.
pub struct Observer {
    pub node: TautNode,
    health: Subscriber<Health>,
    /// The newest beat per node name.
    pub beats: BTreeMap<String, Health>,
}

impl Observer {
    pub fn open(prefix: &str) -> Result<Self, String> {
        let node = NodeBuilder::new("faults-observer")
            .prefix(prefix)
            .handle_signals(false)
            .create()
            .map_err(|e| e.to_string())?;
        let health = node
            .subscriber_with_buffer(&topics::HEALTH, 64)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            node,
            health,
            beats: BTreeMap::new(),
        })
    }

    /// Reads every pending heartbeat.
    pub fn pump(&mut self) {
        while let Ok(Some(h)) = self.health.receive() {
            self.beats.insert(h.name_str(), h);
        }
    }

    /// The pid in the newest beat of `name`.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.beats.get(name).map(|h| h.pid)
    }

    /// The state in the newest beat of `name`.
    pub fn state(&self, name: &str) -> Option<NodeState> {
        self.beats.get(name).and_then(|h| h.state().ok())
    }

    /// Polls heartbeats until `pred` holds; an error naming `what` after `timeout`.
    pub fn wait_for(
        &mut self,
        what: &str,
        timeout: Duration,
        mut pred: impl FnMut(&Self) -> bool,
    ) -> Result<(), String> {
        let t0 = Instant::now();
        loop {
            self.pump();
            if pred(self) {
                return Ok(());
            }
            if t0.elapsed() > timeout {
                return Err(format!(
                    "timed out waiting for {what}; beats: {:?}",
                    self.summary()
                ));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until the set is armed (the sim steps the plant: Running; driveio may
    /// already have faulted, its Running beat can be missed) and returns the pid of `name`.
    pub fn armed_pid(&mut self, name: &str) -> Result<u32, String> {
        self.wait_for("the set to arm", Duration::from_secs(40), |o| {
            o.state("sim") == Some(NodeState::Running) && o.pid(name).is_some()
        })?;
        self.pid(name)
            .ok_or_else(|| format!("no beat from `{name}`"))
    }

    fn summary(&self) -> Vec<(String, u32, u32)> {
        self.beats
            .iter()
            .map(|(n, h)| (n.clone(), h.pid, h.state))
            .collect()
    }
}
