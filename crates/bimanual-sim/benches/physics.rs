//! Cost of the Rapier co-simulation: one engine step (actuation, physics, sensing) and a whole
//! 10 s scenario at 1 kHz with control, physics and sensing.
//!
//! `cargo bench -p bimanual-sim --bench physics`

use std::hint::black_box;

use bimanual_humanoid as humanoid;
use bimanual_kinematics::arm_control::CommandView;
use bimanual_kinematics::control::Level;
use bimanual_sim::engine::Engine;
use bimanual_sim::{EngineKind, PhysicsSettings, RapierEngine, RunConfig, RunOptions, Scenario, Setup, build};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmac").unwrap();
    let setup = Setup::new(&robot, &scenario, &RunOptions::new(Level::Acceleration)).unwrap();
    // Holding the initial posture: the physics step with actuation, feed-forward and sensing.
    let pgs = std::env::var("PGS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(PhysicsSettings::default().pgs_iterations);
    let mut engine = RapierEngine::from_robot(
        &setup,
        &robot,
        PhysicsSettings {
            pgs_iterations: pgs,
            ..Default::default()
        },
    )
    .unwrap();
    let zeros = setup.q0.each_ref().map(|q| vec![0.0; q.len()]);
    let hold = [0, 1].map(|i| CommandView {
        q: &setup.q0[i],
        qd: &zeros[i],
        qdd: &zeros[i],
    });
    let mut t = 0.0;
    c.bench_function(
        "rapier engine step (1 ms: PD + feed-forward + physics + sensing)",
        |b| {
            b.iter(|| {
                engine.advance(hold, t, 1e-3).unwrap();
                t += 1e-3;
                black_box(engine.joint_states()[0].q[0])
            })
        },
    );
    let mut group = c.benchmark_group("whole scenario");
    group.sample_size(10);
    for level in [Level::Position, Level::Velocity, Level::Acceleration] {
        group.bench_function(format!("paper-rmac 10 s at 1 kHz, rapier, {}", level.acronym()), |b| {
            let config = RunConfig::new(RunOptions::new(level), EngineKind::Rapier);
            b.iter(|| {
                let mut built = build(&robot, &scenario, &config).unwrap();
                built.runner.advance(usize::MAX).unwrap();
                black_box(built.runner.record().len())
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
