//! Criterion benches of the per-tick math: one agent tick (estimator + controller), one world
//! tick (sense + apply) at N = 40 and N = 10,000, and the whole in-process engine on fig10 with
//! range + compass estimators. `cargo bench -p bench --bench ticks`.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};

use agents::Agent;
use ipc::{Command, NeighbourObs, SensorSample, sensor_flags as sf};
use model::{InitialConditions, Scenario};
use runner::engine::{FnSink, simulate};
use runner::scenario_source::ScenarioRequest;
use world::{FaultPlan, World};

fn scenario(name: &str, variant: Option<&str>, set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let args = ScenarioRequest::builtin(name, variant, &set);
    runner::scenario_source::load(&args).expect("scenario").runs[0].1.clone()
}

fn sample(neighbours: usize) -> SensorSample {
    let mut s = SensorSample {
        flags: sf::ODOMETRY | sf::FIX | sf::FIX_RANGE | sf::TARGET_IN_RANGE,
        odometry: [1.0, 1.1],
        fix_range: 80.0,
        fix_heading: 0.3,
        ..SensorSample::default()
    };
    for i in 0..neighbours {
        s.neighbours[i] = NeighbourObs::at(3.0 + i as f64, 0.2 * i as f64 - 1.0, i as u32, true);
    }
    s.n_neighbours = neighbours as u32;
    s
}

fn agent_tick(c: &mut Criterion) {
    let mut g = c.benchmark_group("agent_tick");
    g.throughput(Throughput::Elements(1));
    for (label, measurement, neighbours) in [
        ("partial_fix_4_neighbours", "partial", 4),
        ("full_fix_4_neighbours", "full", 4),
        ("truth_0_neighbours", "truth", 0),
    ] {
        let s = scenario("swarm_partial", None, &[&format!("measurement={measurement}")]);
        let ic = InitialConditions::generate(&s);
        let mut smp = sample(neighbours);
        if measurement == "full" {
            smp.flags |= sf::FIX_POSITION;
            smp.fix_position = [60.0, 50.0];
        }
        if measurement == "truth" {
            smp.flags = sf::TRUTH | sf::TARGET_IN_RANGE;
            smp.truth = [60.0, 50.0, 0.3];
        }
        g.bench_function(label, |b| {
            b.iter_batched_ref(
                || Agent::new(&s, 0, &ic.mrvs[0]),
                |a| black_box(a.tick(black_box(&smp))),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn world_tick(c: &mut Criterion) {
    let mut g = c.benchmark_group("world_tick");
    for (label, name, set) in [
        ("n40_fig10", "fig10", vec!["measurement=partial"]),
        ("n10000_swarm10k", "swarm10k", vec!["measurement=partial"]),
    ] {
        let s = scenario(name, if name == "fig10" { Some("cooperation") } else { None }, &set);
        let ic = InitialConditions::generate(&s);
        let n = ic.mrvs.len();
        g.throughput(Throughput::Elements(n as u64));
        let mut w = World::new(&s, &ic);
        let mut samples = vec![SensorSample::default(); n];
        let mut cmds = vec![Command::default(); n];
        for c in cmds.iter_mut() {
            c.track_rates = [0.5, 0.6];
        }
        g.bench_function(label, |b| {
            b.iter(|| {
                w.sense(&mut samples);
                w.apply(&cmds);
            })
        });
    }
    g.finish();
}

fn engine(c: &mut Criterion) {
    let mut g = c.benchmark_group("engine");
    g.sample_size(10);
    let s = scenario("swarm_partial", None, &[]);
    let ic = InitialConditions::generate(&s);
    g.throughput(Throughput::Elements((s.ticks() + 1) * ic.mrvs.len() as u64));
    g.bench_function("swarm_partial_250s_agent_ticks", |b| {
        b.iter(|| {
            let mut sink = FnSink(|_: &world::TickView<'_>| {});
            black_box(simulate(&s, &ic, &FaultPlan::default(), &mut sink).expect("run"));
        })
    });
    let s = scenario("fig3", None, &[]);
    let ic = InitialConditions::generate(&s);
    g.throughput(Throughput::Elements(s.ticks() + 1));
    g.bench_function("fig3_end_to_end", |b| {
        b.iter(|| {
            let mut sink = FnSink(|_: &world::TickView<'_>| {});
            black_box(simulate(&s, &ic, &FaultPlan::default(), &mut sink).expect("run"));
        })
    });
    g.finish();
}

/// Agent ticks as they occur in a real run: every sensor sample of fig10 (cooperation, range +
/// compass estimators) is recorded once, then replayed through fresh agents, timing only
/// `Agent::tick`. This is the agent-ticks/s figure of docs/performance.md.
fn agents_in_a_run(c: &mut Criterion) {
    let mut g = c.benchmark_group("agents_in_fig10");
    g.sample_size(20);
    for measurement in ["partial", "truth"] {
        let s = scenario("fig10", Some("cooperation"), &[&format!("measurement={measurement}")]);
        let ic = InitialConditions::generate(&s);
        let n = ic.mrvs.len();
        let mut recorded: Vec<SensorSample> = Vec::with_capacity(n * (s.ticks() as usize + 1));
        let mut sink = FnSink(|v: &world::TickView<'_>| recorded.extend_from_slice(v.samples));
        simulate(&s, &ic, &FaultPlan::default(), &mut sink).expect("run");
        g.throughput(Throughput::Elements(recorded.len() as u64));
        g.bench_function(measurement, |b| {
            b.iter_batched_ref(
                || (0..n as u32).map(|i| Agent::new(&s, i, &ic.mrvs[i as usize])).collect::<Vec<_>>(),
                |agents| {
                    for (k, smp) in recorded.iter().enumerate() {
                        black_box(agents[k % n].tick(smp));
                    }
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, agent_tick, world_tick, engine, agents_in_a_run);
criterion_main!(benches);
