//! `--ros2-control`: MRVs served from the world process for a ROS 2 controller, over one run.

use std::sync::atomic::AtomicBool;
#[cfg(feature = "ros2")]
use std::time::{Duration, Instant};

#[cfg(feature = "ros2")]
use anyhow::Context;
use anyhow::Result;

use model::Scenario;

use super::WorldOptions;

/// `--ros2-control`: the thread that serves the ROS 2 controlled MRVs as agents of the run.
pub(super) struct Ros2Control {
    #[cfg(feature = "ros2")]
    thread: Option<std::thread::JoinHandle<Result<remote::ros2::ControlReport>>>,
    #[cfg(feature = "ros2")]
    done: std::sync::Arc<AtomicBool>,
}

impl Ros2Control {
    pub(super) fn start(opts: &WorldOptions, s: &Scenario, stop: &'static AtomicBool) -> Result<Self> {
        #[cfg(feature = "ros2")]
        {
            let done = std::sync::Arc::new(AtomicBool::new(false));
            let (Some(node), false) = (opts.ros2.node().cloned(), opts.ros2_control.is_empty()) else {
                return Ok(Self { thread: None, done });
            };
            let answering = match opts.realtime {
                Some(_) => remote::ros2::Answering::Realtime,
                None => remote::ros2::Answering::Lockstep { deadline: opts.deadline },
            };
            let (run, ids, scenario) = (opts.run_id.clone(), opts.ros2_control.clone(), s.clone());
            let flag = done.clone();
            let thread = std::thread::Builder::new()
                .name("ros2-control".into())
                .spawn(move || remote::ros2::serve_control(&node, &run, &ids, &scenario, answering, stop, &flag))
                .context("starting the --ros2-control thread")?;
            Ok(Self { thread: Some(thread), done })
        }
        #[cfg(not(feature = "ros2"))]
        {
            let _ = (opts, s, stop);
            Ok(Self {})
        }
    }

    /// After the world told every agent to stop: waits for the thread and puts its account
    /// into the run's `summary.json`.
    pub(super) fn finish(self, ros2: &live::Ros2Request) {
        #[cfg(feature = "ros2")]
        {
            let mut this = self;
            if let Some(t) = this.thread.take() {
                let deadline = Instant::now() + Duration::from_secs(2);
                while !t.is_finished() && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(5));
                }
                this.done.store(true, std::sync::atomic::Ordering::Relaxed);
                match t.join() {
                    Ok(Ok(report)) => ros2.set_control(serde_json::to_value(report).unwrap_or_default()),
                    Ok(Err(e)) => tracing::error!("--ros2-control: {e:#}"),
                    Err(_) => tracing::error!("--ros2-control: its thread panicked"),
                }
            }
        }
        #[cfg(not(feature = "ros2"))]
        let _ = (self, ros2);
    }
}

impl Drop for Ros2Control {
    fn drop(&mut self) {
        #[cfg(feature = "ros2")]
        {
            self.done.store(true, std::sync::atomic::Ordering::Relaxed);
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }
}
