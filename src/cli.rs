//! Command-line flags. One struct per mode; shared groups are flattened.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

#[derive(Debug, Parser)]
#[command(
    name = "swarm",
    version,
    about = "Micro-robot swarm simulator (Schaub & Junkins): in-process or one OS process per MRV over iceoryx2"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario in one process (the reference engine).
    Sim(SimArgs),
    /// Run a scenario with every MRV as its own OS process over zero-copy iceoryx2 (world + launcher).
    Run(RunArgs),
    /// Run only the world process and wait for agents started by hand (`swarm agent`).
    World(RunArgs),
    /// Run a real-time run again in lockstep under its recorded schedule (`schedule.bin`):
    /// the same samples answered, the same commands applied, every failure at its tick.
    Replay(ReplayArgs),
    /// Run one agent process (started by `swarm run`, or by hand for `swarm world`).
    Agent(AgentArgs),
    /// Monte Carlo over seeds and parameter sweeps: the report's stochastic model of arrivals.
    Mc(McArgs),
    /// Regenerate docs/study.md: arrival statistics and the checks of the report's claims.
    Study(StudyArgs),
    /// Measure the engine, the transport and the baselines; print a markdown table.
    Bench(BenchArgs),
    /// Redraw every figure of a run folder from its recording (`run.bin`).
    Plot(PlotArgs),
    /// Write `view.html`, a self-contained animated viewer of a run folder.
    View(ViewArgs),
    /// Convert a run folder's recording (`run.bin`) for other tools: `--mcap` writes `run.mcap`.
    Export(ExportArgs),
    /// Remove the shared-memory files and iceoryx2 root paths (both in /dev/shm) left by dead runs.
    Clean(CleanArgs),
    /// List the built-in scenarios.
    Scenarios,
    /// Print the wire layout generated from ipc/src/msg.rs: the C header or the Python layout
    /// (the checked-in copies are this output; a test compares them).
    Protocol(ProtocolArgs),
    /// A peer of the `swarm bench` baselines (started by `swarm bench`).
    #[command(hide = true)]
    BenchPeer(BenchPeerArgs),
    /// The world side of a Zenoh bridge (started by `swarm run --listen`).
    // Without the `zenoh` feature they stay parseable (to say how to get them) but unlisted.
    #[cfg_attr(not(feature = "zenoh"), command(hide = true))]
    Bridge(BridgeArgs),
    /// Run agents of a remote world here, through a Zenoh bridge.
    #[cfg_attr(not(feature = "zenoh"), command(hide = true))]
    Agents(AgentsArgs),
}

#[derive(Debug, Clone, Args)]
pub struct BridgeArgs {
    #[arg(long)]
    pub run: String,
    /// The remote agents, `A..B`.
    #[arg(long, value_name = "A..B")]
    pub ids: String,
    /// Zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447`.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: String,
    /// Zenoh configuration file (JSON5) for TLS certificates, authentication and access control;
    /// the bridge sets only mode, endpoints and scouting on top of it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
}

#[derive(Debug, Clone, Args)]
pub struct AgentsArgs {
    /// Run id of the world.
    #[arg(long)]
    pub run: String,
    /// The agents to run here, `A..B`.
    #[arg(long, value_name = "A..B")]
    pub ids: String,
    /// Zenoh endpoint of the world's bridge, e.g. `tcp/10.0.0.1:7447`.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: String,
    /// Zenoh configuration file (JSON5) for TLS certificates, authentication and access control;
    /// the bridge sets only mode, endpoints and scouting on top of it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// Run id of this host's own iceoryx2 namespace (default `<run>-r<A>`, A the first id).
    #[arg(long)]
    pub local_run: Option<String>,
    /// Give up if no world answers after this many seconds.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub join_timeout: f64,
    /// Stop the agents when nothing arrives from the world for this many seconds (the world
    /// side sends at least every 0.5 s).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub link_timeout: f64,
    /// Refuse to join unless the world runs this scenario (the hash the world prints).
    #[arg(long, value_name = "HEX")]
    pub expect_scenario: Option<String>,
}

#[derive(Debug, Clone, Args)]
pub struct BenchPeerArgs {
    /// `iox`, `uds`, `futex` or `hog`.
    #[arg(long)]
    pub transport: String,
    #[arg(long, default_value = "")]
    pub run: String,
    #[arg(long, default_value = "")]
    pub socket: String,
    #[arg(long)]
    pub id: u32,
    /// `block`, `spin` or `barrier`.
    #[arg(long, default_value = "block")]
    pub wait: ipc::Wake,
}

/// Which scenario, and how to change it.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// A built-in scenario (see `swarm scenarios`) or a TOML file. Default: fig10.
    pub scenario: Option<String>,
    /// Base seed of every random draw (overrides the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override a scenario field by its TOML path, e.g. `--set dt=0.1 --set control.k1=4`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// `off` switches every injected noise off (the filter keeps its noise model).
    #[arg(long, value_enum)]
    pub noise: Option<OnOff>,
    /// Starting states `id,x,y,theta[,parked]` (in that order, or any order under a header that
    /// names them); replaces the scenario's swarm.
    #[arg(long, value_name = "FILE.csv")]
    pub initial: Option<PathBuf>,
    /// Run only this variant of the scenario (e.g. `cooperation`).
    #[arg(long)]
    pub variant: Option<String>,
}

impl ScenarioArgs {
    /// What the flags ask the scenario loader for.
    pub fn request(&self) -> runner::scenario_source::ScenarioRequest {
        runner::scenario_source::ScenarioRequest {
            scenario: self.scenario.clone(),
            seed: self.seed,
            set: self.set.clone(),
            noise: self.noise.map(|n| n == OnOff::On),
            initial: self.initial.clone(),
            variant: self.variant.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Output folder. Default: `out/<scenario>-<seed>/`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Serve the run live over the Foxglove WebSocket protocol, at `--foxglove` (127.0.0.1:8765)
    /// or `--foxglove=HOST:PORT` (port 0: any free port). Needs the `foxglove` feature.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, require_equals = true,
          default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<String>,
    /// With `--foxglove`: simulated seconds per wall second while a client watches a lockstep or
    /// in-process run (0: as fast as it goes). Default 10. The result does not change.
    #[arg(long, value_name = "SPEEDUP", allow_negative_numbers = true)]
    pub pace: Option<f64>,
    /// With `--foxglove`: before the first tick, wait up to S seconds for a client to connect
    /// (lockstep and in-process runs), so a watcher sees the run from its start.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub foxglove_wait: Option<f64>,
    /// Publish the run to ROS 2 over rmw_zenoh as the node `/mrv_swarm` (`/clock`, `/tf`,
    /// `/swarm/markers`, `/mrv_I/pose`, `/mrv_I/estimate`, `/mrv_I/mode`), connected to the
    /// Zenoh router at `--ros2` (tcp/localhost:7447) or `--ros2=ENDPOINT`. Needs the `ros2` feature.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, require_equals = true,
          default_missing_value = "tcp/localhost:7447")]
    pub ros2: Option<String>,
    /// With `--ros2`: the ROS domain id (default: `$ROS_DOMAIN_ID`, else 0).
    #[arg(long, value_name = "ID")]
    pub ros2_domain: Option<u32>,
}

impl OutputArgs {
    /// What these flags ask of the live sinks.
    pub fn live(&self) -> live::LiveOptions {
        live::LiveOptions {
            foxglove: self.foxglove.clone(),
            pace: self.pace,
            foxglove_wait: self.foxglove_wait,
            ros2: self.ros2.clone(),
            ros2_domain: self.ros2_domain,
            quiet: self.quiet,
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// Freeze MRV I at time T (`I@T`, the in-process twin of `swarm run --kill I@T`), or
    /// between T1 and T2 (`I@T1..T2`, the twin of `--freeze`). Repeatable.
    #[arg(long = "freeze-mrv", value_name = "I@T[..T2]")]
    pub freeze_mrv: Vec<String>,
    /// Restart a frozen (killed) MRV's agent with a fresh filter S simulated seconds later.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub restart_after: Option<f64>,
}

#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[command(flatten)]
    pub output: OutputArgs,
    /// SIGKILL agent I at simulated time T (`I@T`), or K agents chosen from the seed
    /// (`random:K@T`). Repeatable.
    #[arg(long, value_name = "I@T")]
    pub kill: Vec<String>,
    /// SIGSTOP agent I at T1 and SIGCONT it at T2 (`I@T1..T2`). Repeatable.
    #[arg(long, value_name = "I@T1..T2")]
    pub freeze: Vec<String>,
    /// Same as `swarm sim --freeze-mrv` (accepted so one fault plan works for both).
    #[arg(long = "freeze-mrv", value_name = "I@T[..T2]")]
    pub freeze_mrv: Vec<String>,
    /// Respawn a killed agent S simulated seconds later, with a fresh filter.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub restart_after: Option<f64>,
    /// Real time: tick every dt/SPEEDUP of wall time and apply each agent's latest command
    /// (zero-order hold). Default: lockstep.
    #[arg(long, value_name = "SPEEDUP", allow_negative_numbers = true)]
    pub realtime: Option<f64>,
    /// Lockstep: how long the world waits for an agent's answer before it is silent (ms).
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    pub deadline_ms: u64,
    /// Run id: names the iceoryx2 namespace. Default: a fresh random id.
    #[arg(long)]
    pub run: Option<String>,
    /// How processes wait: `auto`, `block`, `spin`, `hybrid:US` (poll US µs, then block),
    /// `yield:US` (poll and yield the core US µs, then block) or `barrier[:US]` (one futex
    /// wake-up for the whole tick; built-in agents only).
    #[arg(long, default_value = "auto")]
    pub wake: ipc::Wake,
    /// Record per-stage latency histograms and write `latency.json` and `latency.png`.
    #[arg(long)]
    pub profile: bool,
    /// Agents the world does not spawn (started elsewhere), e.g. `20..39`. Repeatable: one
    /// range per agents host, each with its own `--listen`.
    #[arg(long, value_name = "A..B")]
    pub remote_agents: Vec<String>,
    /// With `--remote-agents`: the remote agents are on another host, reached through a Zenoh
    /// bridge listening here, e.g. `tcp/10.0.0.1:7447` (needs the `zenoh` feature). Repeatable:
    /// the k-th `--listen` serves the k-th `--remote-agents` range.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// With `--listen`: Zenoh configuration file (JSON5) for TLS, authentication and access control.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// How long the world waits for all agents to say hello (s).
    #[arg(long, value_name = "S", default_value_t = 60.0, allow_negative_numbers = true)]
    pub join_timeout: f64,
    /// Run your own program as the agent of every MRV, or of MRVs A..B (`20..39=CMD`): the
    /// world spawns CMD (split like a shell, no shell) with `MRV_RUN` and `MRV_ID` set, and
    /// `{run}`, `{id}` in CMD replaced. Repeatable; a later flag wins for the ids it names.
    #[arg(long = "agent-command", value_name = "[A..B=]CMD")]
    pub agent_command: Vec<String>,
    /// Run a C or C++ controller library as the agent of every MRV, or of MRVs A..B
    /// (`0..19=./libmine.so`): each MRV's `mrv-agent --controller LIB` calls its C ABI
    /// (`ipc/include/mrv_controller.h`) once per tick. Repeatable; a later flag wins.
    #[arg(long = "controller", value_name = "[A..B=]LIB.so")]
    pub controller: Vec<String>,
    /// With `--ros2`: MRVs A..B take their track rates from a ROS 2 node, a
    /// `geometry_msgs/msg/Twist` on `/mrv_I/cmd_vel` per tick, against their sensor samples on
    /// `/mrv_I/sensors` (lockstep: the world waits for each tick's Twist, with `--deadline-ms`).
    #[arg(long = "ros2-control", value_name = "A..B")]
    pub ros2_control: Vec<String>,
    /// Exit with status 3 (after writing the run folder) when any agent failed unplanned:
    /// died, fell silent, was frozen as faulty, or had an answer dropped. The scenario key
    /// `faults.strict = true` does the same.
    #[arg(long)]
    pub strict: bool,
    /// One process hosts up to K consecutive MRVs of one program (the built-in agent, a
    /// `--controller`, or an `--agent-command` of the Python kit), each with its own ports,
    /// state and step; it wakes once per tick for all of them. Same bytes; but a kill, freeze
    /// or crash takes all K, so planned faults are refused with K > 1.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub agents_per_process: u32,
    /// Start every agent of an `--agent-command` as its own program. By default the program's
    /// first process is offered to be its agents' fork server (the Python kit takes it: its
    /// imports are paid once, and each agent and each restart is a fork of it).
    #[arg(long)]
    pub no_fork_server: bool,
}

#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The real-time run's folder (the `--out` of `swarm run --realtime S`).
    #[arg(value_name = "RUN")]
    pub folder: PathBuf,
    /// Output folder. Default: `RUN-replay` beside RUN.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// What-if: replay the same schedule with this program as the agent of every MRV, or of
    /// MRVs A..B (`20..39=CMD`), as `swarm run --agent-command` (a later flag wins; relative
    /// paths are read in the recorded run's directory).
    #[arg(long = "agent-command", value_name = "[A..B=]CMD")]
    pub agent_command: Vec<String>,
    /// What-if: a C or C++ controller library for every MRV or MRVs A..B, as `swarm run --controller`.
    #[arg(long = "controller", value_name = "[A..B=]LIB.so")]
    pub controller: Vec<String>,
    /// Start the programs the recording names (its `--agent-command`s and `--controller`s)
    /// without their being given again here. Without it a replay refuses to start a program
    /// it was not asked for on this command line: a recording is whoever sent it's input.
    #[arg(long)]
    pub trust_recorded_programs: bool,
    /// Pause after this tick's exchange with every agent process alive (attach a debugger);
    /// Ctrl-C then ends the replay and writes its folder up to this tick.
    #[arg(long, value_name = "TICK")]
    pub until: Option<u64>,
    /// When an agent's answer differs from the recording (a non-deterministic agent): say so
    /// and `continue` with the new answers, or `stop` the replay at that tick.
    #[arg(long, value_enum, default_value_t = OnDivergence::Continue)]
    pub on_divergence: OnDivergence,
    /// How long the world waits for each answer before the replay ends (a replayed agent that
    /// does not answer cannot be replayed). Default: the run's `--deadline-ms`; a debugger that
    /// holds an agent needs a long one.
    #[arg(long, value_name = "MS")]
    pub deadline_ms: Option<u64>,
    /// Run id of the replay: names its iceoryx2 namespace. Default: a fresh random id.
    #[arg(long)]
    pub run: Option<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `swarm replay --on-divergence`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnDivergence {
    Continue,
    Stop,
}

/// `swarm agent`'s flags, read by the one agent-flag parser (`runtime::agent_process::parse_flags`,
/// the lean `mrv-agent`'s too): `--run RUN --id ID [--wake POLICY] [--join-timeout S]`.
#[derive(Debug, Clone, Args)]
#[command(disable_help_flag = true, disable_version_flag = true)]
pub struct AgentArgs {
    /// `--run RUN --id ID [--wake auto|block|spin|hybrid:US|yield:US] [--join-timeout S]`
    /// (`swarm agent --help` prints them all)
    #[arg(num_args = 0.., allow_hyphen_values = true, trailing_var_arg = true, value_name = "FLAGS")]
    pub flags: Vec<String>,
}

#[derive(Debug, Clone, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct McArgs {
    #[command(subcommand)]
    pub action: Option<McAction>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Seeds per condition.
    #[arg(long, default_value_t = 100)]
    pub runs: u32,
    /// Sweep a scenario field over values: `--sweep control.cooperation=true,false`. Repeatable;
    /// conditions are all combinations.
    #[arg(long, value_name = "KEY=V1,V2,...")]
    pub sweep: Vec<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder. Default: `out/mc-<scenario>-<seed>/`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only shard I of N (1 ≤ I ≤ N): the runs r with r mod N = I − 1 of every condition
    /// (seed = base + r), on any machine; `swarm mc merge` joins the shards' folders.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Every sample is a real multi-process run (lockstep unless --realtime).
    #[arg(long)]
    pub processes: bool,
    /// Run your own program as the agent of every MRV, or of MRVs A..B, in every run (as
    /// `swarm run --agent-command`; implies --processes). Repeatable; a later flag wins for the
    /// ids it names.
    #[arg(long = "agent-command", value_name = "[A..B=]CMD")]
    pub agent_command: Vec<String>,
    /// Name an agent program for `--sweep agent=builtin,NAME` (`builtin` is the built-in
    /// agent): `--agent mine='python3 my_agent.py'` (CMD as in --agent-command, `A..B=` too).
    /// Repeatable; implies --processes.
    #[arg(long = "agent", value_name = "NAME=CMD")]
    pub agent: Vec<String>,
    /// With --processes: real time at this speed-up.
    #[arg(long, value_name = "SPEEDUP")]
    pub realtime: Option<f64>,
    /// With --processes: fresh agent processes for every run, as `swarm run` starts them
    /// (slower: by default each worker's agents serve run after run of a condition, built anew
    /// for each). A study that differs warm and cold has an agent that keeps state between runs.
    #[arg(long)]
    pub cold: bool,
    /// With --processes: how long the world waits for an agent's answer before it is silent
    /// (ms; a study waits longer than `swarm run`'s 1000 by default: a silence changes a sample).
    #[arg(long, value_name = "MS", default_value_t = 30_000)]
    pub deadline_ms: u64,
    /// With --processes: one process hosts up to K consecutive MRVs of one program (as
    /// `swarm run --agents-per-process`): fewer processes to start and wake on a small machine.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub agents_per_process: u32,
    /// With --processes: start every agent of an `--agent-command` as its own program (no fork
    /// server; as `swarm run --no-fork-server`).
    #[arg(long)]
    pub no_fork_server: bool,
    /// Exit with status 3 (after writing every file) when any run had an agent failure (died,
    /// fell silent, frozen as faulty, held or dropped answers, ended with another status than
    /// 0). The scenario key `faults.strict = true` does the same.
    #[arg(long)]
    pub strict: bool,
    /// The paired comparisons' table for a paper, written beside comparisons.csv:
    /// `markdown` (comparisons.md) or `latex` (comparisons.tex).
    #[arg(long, value_parser = table_parser(), default_value = "markdown")]
    pub table: mc::folder::TableFormat,
    /// Submit the study as shards instead of running it here: `slurm` writes an array job (one
    /// task per shard) and a merge job that runs after every task has ended, and submits both
    /// with `sbatch`; `parallel` runs the shards with GNU parallel, then merges. The scripts,
    /// the shards' folders and their logs go to `<out>-shards/` (`swarm mc status` reads it).
    #[arg(long, value_name = "SCHEDULER", value_parser = scheduler_parser())]
    pub submit: Option<mc::cluster::Scheduler>,
    /// With --submit: how many shards (array tasks) the study is cut into.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub shards: Option<u32>,
    /// With --submit: CPUs of each shard, its `--jobs` (Slurm: `--cpus-per-task`). Default:
    /// `--jobs`, else 1.
    #[arg(long, value_name = "C", value_parser = clap::value_parser!(u32).range(1..))]
    pub cpus_per_task: Option<u32>,
    /// With --submit slurm: the partition of every job (`sbatch --partition`).
    #[arg(long, value_name = "NAME")]
    pub partition: Option<String>,
    /// With --submit slurm: each task's time limit (`sbatch --time`, e.g. `0:30:00`).
    #[arg(long, value_name = "TIME")]
    pub time: Option<String>,
    /// With --submit slurm: one more `sbatch` flag for every job (`--sbatch-arg=--mail-type=END`;
    /// repeatable), written as an `#SBATCH` line.
    #[arg(long = "sbatch-arg", value_name = "FLAG", allow_hyphen_values = true)]
    pub sbatch_arg: Vec<String>,
    /// With --submit parallel: GNU parallel's `-S` hosts (`host1,host2`; `:` is this machine),
    /// which must see this folder at the same path (a shared file system) and `swarm` at its path.
    #[arg(long, value_name = "HOSTS")]
    pub hosts: Option<String>,
    /// With --submit: write the scripts into `<out>-shards/` and submit nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `--submit`'s values: `mc::cluster::Scheduler`'s names.
fn scheduler_parser() -> impl clap::builder::TypedValueParser<Value = mc::cluster::Scheduler> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(mc::cluster::Scheduler::ALL.map(mc::cluster::Scheduler::name))
        .map(|s| mc::cluster::Scheduler::from_name(&s).expect("a possible value is a scheduler's name"))
}

fn table_parser() -> impl clap::builder::TypedValueParser<Value = mc::folder::TableFormat> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(mc::folder::TableFormat::ALL.map(mc::folder::TableFormat::name))
        .map(|s| mc::folder::TableFormat::from_name(&s).expect("a possible value is a table format's name"))
}

#[derive(Debug, Clone, Subcommand)]
pub enum McAction {
    /// Join the folders of `swarm mc … --shard I/N` (every shard of one study, once each) into
    /// the `runs.csv`, `conditions.csv` and `conditions.json` of the unsharded run.
    Merge(McMergeArgs),
    /// Where a study submitted with `swarm mc --submit` stands: which shards are done, pending,
    /// running, interrupted, failed or missing, and the command that runs the missing ones again.
    Status(McStatusArgs),
}

#[derive(Debug, Clone, Args)]
pub struct McStatusArgs {
    /// The submission folder (`<out>-shards`), or the study's `--out` folder.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}

#[derive(Debug, Clone, Args)]
pub struct McMergeArgs {
    /// The shard folders (each holds `samples.bin`), or the folder of a `swarm mc --submit`
    /// (`<out>-shards`: every shard of it must be done).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output folder. Default: the submission's `--out`, else `out/mc-<scenario>-<seed>/`, as
    /// the unsharded run.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The comparison tables for a paper: `markdown` (comparisons.md) or `latex`
    /// (comparisons.tex), as `swarm mc --table`.
    #[arg(long, value_parser = table_parser(), default_value = "markdown")]
    pub table: mc::folder::TableFormat,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Args)]
pub struct StudyArgs {
    /// Runs per condition (the estimator parts use at least 10 seeds).
    #[arg(long, default_value_t = 100)]
    pub runs: u32,
    /// Folder that receives study.md and study/*.png.
    #[arg(long, default_value = "docs")]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    #[arg(long, short)]
    pub quiet: bool,
    /// Real-time speed-ups of the robustness section's runs with real processes
    /// (comma-separated; `none` for none).
    #[arg(long, value_name = "S,S,…", default_value = "10,50,100,250,500")]
    pub realtime_speeds: String,
    /// Wall-clock seconds those real-process runs may take together, split evenly over the
    /// speed-ups (each gets as many runs as fit, at least 2).
    #[arg(long, value_name = "SECONDS", default_value_t = 600.0)]
    pub realtime_budget: f64,
}

#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// A short version (CI smoke test): fewer sizes, fewer ticks.
    #[arg(long)]
    pub quick: bool,
    /// Also write the tables to this markdown file. A file that holds the markers
    /// `<!-- swarm bench: begin -->` and `<!-- swarm bench: end -->` (docs/performance.md) keeps
    /// everything outside them; any other file is replaced.
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Deprecated name of `--markdown` (kept for scripts; says so on stderr).
    #[arg(long, value_name = "FILE", hide = true, conflicts_with = "markdown")]
    pub out: Option<PathBuf>,
    /// Run only these sections (comma-separated or repeated): engine, latency, messages, telemetry, lockstep,
    /// loaded, bridge, roundtrip, python, controllers, realtime, startup, study, ceiling, foxglove, ros2.
    #[arg(long, value_name = "SECTION")]
    pub only: Vec<String>,
    /// Python interpreter with iceoryx2 for the Python-agent rows (default: the test venv
    /// `target/python-venv-4` if there, else `python3`).
    #[arg(long, value_name = "PATH")]
    pub python: Option<PathBuf>,
}

#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// A run folder written by `swarm sim` or `swarm run`.
    pub dir: PathBuf,
    /// Draw `value_NAME.png` instead: one of the values the agents declared of their own, every
    /// MRV that declares it over time (docs/your-agent.md, "Values and modes of your own").
    #[arg(long, value_name = "NAME")]
    pub value: Option<String>,
}

#[derive(Debug, Clone, Args)]
pub struct ViewArgs {
    /// A run folder written by `swarm sim` or `swarm run`.
    pub dir: PathBuf,
}

#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// Run folders (or scenario folders with one sub-folder per variant).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Write `run.mcap` (Foxglove, the Python `mcap` package) next to `run.bin`. Needs the
    /// `foxglove` feature.
    #[arg(long)]
    pub mcap: bool,
    /// Write `messages.csv` next to `run.bin`: every message sent and delivered (a run with
    /// `comms.message_bytes > 0`; columns in docs/outputs.md).
    #[arg(long)]
    pub messages: bool,
    /// Write `telemetry.csv` next to `run.bin`: the values the agents declared of their own, a
    /// row per recorded tick and MRV, a column per value (docs/outputs.md).
    #[arg(long)]
    pub telemetry: bool,
    /// With `--mcap`: `foxglove` (`run.mcap`: Foxglove schemas and JSON) or `ros2`
    /// (`run.ros2.mcap`: a rosbag2 MCAP of the `--ros2` topics, CDR with `ros2msg` schemas, for
    /// `ros2 bag play`).
    #[arg(long, value_enum, default_value = "foxglove")]
    pub profile: ExportProfile,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ExportProfile {
    Foxglove,
    Ros2,
}

#[derive(Debug, Clone, Args)]
pub struct ProtocolArgs {
    /// `c`: ipc/include/mrv_protocol.h; `python`: python/mrv_agent/layout.py.
    #[arg(long, value_enum)]
    pub emit: Emit,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Emit {
    /// The wire layout's C header (`ipc/include/mrv_protocol.h`).
    C,
    /// The wire layout for the Python kit (`python/mrv_agent/layout.py`).
    Python,
    /// The C ABI of a controller library (`ipc/include/mrv_controller.h`).
    Controller,
}

#[derive(Debug, Clone, Args)]
pub struct CleanArgs {
    /// Only this run id (repeatable; default: every mrv-swarm run whose processes are gone).
    #[arg(long)]
    pub run: Vec<String>,
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn zenoh_modes_are_listed_only_when_built_in() {
        let cli = super::Cli::command();
        for mode in ["bridge", "agents"] {
            let sub = cli.find_subcommand(mode).expect(mode);
            // Still parseable without the feature (to say how to get it), but not in --help.
            assert_eq!(sub.is_hide_set(), !cfg!(feature = "zenoh"), "{mode}");
        }
        assert!(cli.find_subcommand("bench-peer").expect("bench-peer").is_hide_set());
    }
}
