//! taut-logger: writes every sample of every topic into one MCAP file.
//!
//! Subscribes to the whole topic table with deep buffers, is woken by any
//! arrival, and hands each sample to a writer thread ([`taut::logsink`]), so a
//! slow disk never delays the receive side, and the receive side never
//! delays a publisher (publishers overwrite, never block). Drops are counted
//! and reported in the heartbeat; sequence gaps show in `taut report`. A log that
//! cannot even be created (disk full, read-only directory) is reported and the logger
//! runs on without it, every sample counted as dropped (FAULTS 17).

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use taut::logsink::LogSink;
use taut::mcaplog::{meta, ChannelId, McapLog};
use taut::msg::{NodeState, Sample};
use taut::node::{now_ns, Input, NodeBuilder, Subscriber, TautNode, Wake};
use taut::topics::{for_each_topic, Topic, TopicVisitor, MAX_BUFFER};

/// Log every topic of the prefix into one MCAP file (JSON messages with
/// jsonschema schemas, zstd chunks, summary and index), openable in Foxglove.
#[derive(Debug, Parser)]
#[command(name = "taut-logger", version)]
struct Args {
    /// MCAP file to write (parent folders are created).
    #[arg(long)]
    out: PathBuf,
    /// Robot file, recorded in the log's run metadata (default: built-in robot).
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Extra run metadata, KEY=VALUE (repeatable), e.g. law=smc-ht.
    #[arg(long = "meta", value_name = "KEY=VALUE")]
    meta: Vec<String>,
    /// Writer queue, samples. Past it samples are dropped and counted.
    #[arg(long, default_value_t = 65_536)]
    queue: usize,
}

/// One topic: its subscriber and its MCAP channel.
trait Drain {
    fn input(&self) -> &dyn Input;
    /// Moves every pending sample into the sink (or nowhere when there is no log);
    /// returns how many were received.
    fn drain(&self, sink: Option<&LogSink>) -> Result<u64>;
}

struct TopicDrain<T: Sample> {
    sub: Subscriber<T>,
    /// `None` when the log could not be created: samples are read and counted as dropped.
    ch: Option<ChannelId>,
}

impl<T: Sample> Drain for TopicDrain<T> {
    fn input(&self) -> &dyn Input {
        &self.sub
    }
    fn drain(&self, sink: Option<&LogSink>) -> Result<u64> {
        let mut n = 0;
        while let Some(s) = self.sub.receive()? {
            if let (Some(sink), Some(ch)) = (sink, self.ch) {
                sink.submit(ch, s, now_ns());
            }
            n += 1;
        }
        Ok(n)
    }
}

/// Subscribes to every topic and registers its channel.
struct Subscribe<'a> {
    node: &'a TautNode,
    log: Option<&'a mut McapLog>,
    drains: Vec<Box<dyn Drain>>,
    error: Option<anyhow::Error>,
}

impl TopicVisitor for Subscribe<'_> {
    fn visit<T: Sample>(&mut self, topic: &Topic<T>) {
        if self.error.is_some() {
            return;
        }
        let r = (|| -> Result<Box<dyn Drain>> {
            let sub = self.node.subscriber_with_buffer(topic, MAX_BUFFER)?;
            let ch = match self.log.as_deref_mut() {
                Some(log) => Some(log.channel::<T>(topic.name)?),
                None => None,
            };
            Ok(Box::new(TopicDrain { sub, ch }))
        })();
        match r {
            Ok(d) => self.drains.push(d),
            Err(e) => self.error = Some(e.context(format!("topic `{}`", topic.name))),
        }
    }
}

fn main() -> Result<()> {
    let a = Args::parse();
    let robot = match &a.robot {
        Some(p) => taut::robot::Robot::load(p)?,
        None => taut::robot::Robot::lab_default()?,
    };
    let mut metadata = vec![
        (meta::ROBOT, robot.name.clone()),
        (meta::F_MIN_N, robot.f_min_n.to_string()),
        (meta::F_MAX_N, robot.f_max_n.to_string()),
    ];
    let extra: Vec<(String, String)> = a
        .meta
        .iter()
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .context(format!("--meta `{kv}`: expected KEY=VALUE"))
        })
        .collect::<Result<_>>()?;
    metadata.extend(extra.iter().map(|(k, v)| (k.as_str(), v.clone())));
    let node = NodeBuilder::new("logger").create()?;
    // A log that cannot be created (disk full, read-only, FAULTS 17) is reported, and the
    // logger runs on without it, counting every sample as dropped: the robot never
    // stops for its log.
    keep_existing(&a.out);
    let mut log = match McapLog::create(&a.out, &metadata) {
        Ok(l) => Some(l),
        Err(e) => {
            eprintln!("logger: {e}; logging nothing, every sample counts as dropped; control is unaffected");
            None
        }
    };
    let mut s = Subscribe {
        node: &node,
        log: log.as_mut(),
        drains: Vec::new(),
        error: None,
    };
    for_each_topic(&mut s);
    if let Some(e) = s.error {
        return Err(e);
    }
    let drains = s.drains;
    let sink = log.map(|l| LogSink::start(l, a.queue));
    let inputs: Vec<&dyn Input> = drains.iter().map(|d| d.input()).collect();
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &inputs)?;
    node.set_state(NodeState::Running);
    // Samples received with no log to write them to.
    let mut lost = 0u64;
    loop {
        match waiter.wait(Duration::from_millis(100))? {
            Wake::Shutdown => break,
            Wake::Timeout => {}
            Wake::Inputs(_) => {
                for d in &drains {
                    let n = d.drain(sink.as_ref())?;
                    node.add_ticks(n);
                    lost += if sink.is_none() { n } else { 0 };
                }
            }
        }
        let dropped = sink.as_ref().map_or(lost, |s| {
            s.counters()
                .dropped
                .load(std::sync::atomic::Ordering::Relaxed)
        });
        node.set_dropped(dropped);
    }
    node.set_state(NodeState::Stopping);
    // What arrived before the stop is written too.
    for d in &drains {
        d.drain(sink.as_ref())?;
    }
    let Some(sink) = sink else {
        eprintln!(
            "logger: no log was written to {}; {lost} samples dropped",
            a.out.display()
        );
        return Ok(());
    };
    let stats = sink
        .finish()
        .with_context(|| format!("finishing {}", a.out.display()))?;
    let total: u64 = stats.messages.values().sum();
    eprintln!(
        "logger: wrote {total} messages in {} chunks to {}",
        stats.chunks,
        a.out.display()
    );
    Ok(())
}

/// A log already at `out` (a restarted logger's earlier part of the run, FAULTS 3) is
/// never overwritten: it is moved aside to `<stem>.<n>.<ext>`, the first free n ≥ 1.
fn keep_existing(out: &std::path::Path) {
    if !out.is_file() {
        return;
    }
    let ext = out.extension().map(|e| e.to_string_lossy().into_owned());
    for n in 1..1000 {
        let mut name = out.with_extension("").into_os_string();
        name.push(format!(".{n}"));
        if let Some(e) = &ext {
            name.push(format!(".{e}"));
        }
        let aside = PathBuf::from(name);
        if aside.exists() {
            continue;
        }
        match std::fs::rename(out, &aside) {
            Ok(()) => eprintln!("logger: kept the earlier log as {}", aside.display()),
            Err(e) => eprintln!("logger: cannot move {} aside: {e}", out.display()),
        }
        return;
    }
}
