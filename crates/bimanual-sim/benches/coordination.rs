//! Cost of one coordinated control step for both arms (trajectory sample, closed-chain
//! resolution, both controllers) and of a whole 10 s scenario at 1 kHz on the kinematic engine.
//!
//! `cargo bench -p bimanual-sim --bench coordination`

use std::hint::black_box;

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_kinematics::coordination::{Coordinator, JointState};
use bimanual_sim::{EngineKind, RunConfig, RunOptions, Scenario, Setup, build};
use criterion::{Criterion, criterion_group, criterion_main};

fn setup(level: Level) -> Setup {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    Setup::new(&robot, &scenario, &RunOptions::new(level)).unwrap()
}

fn bench(c: &mut Criterion) {
    for level in [Level::Velocity, Level::Acceleration, Level::Position] {
        let s = setup(level);
        let q0 = [s.q0[0].as_slice(), s.q0[1].as_slice()];
        let mut coord = Coordinator::new([&s.chains[0], &s.chains[1]], s.grasp, q0, s.settings).unwrap();
        let mut state = q0.map(JointState::at_rest);
        let traj = s.scenario.trajectory.clone();
        let (dt, n) = (s.control_period_s, s.n_steps);
        let mut k = 0usize;
        c.bench_function(&format!("coordinated step, both arms, {}", level.acronym()), |b| {
            b.iter(|| {
                // Walk along the whole trajectory, restarting from the initial posture at the end.
                if k == n {
                    k = 0;
                    coord = Coordinator::new([&s.chains[0], &s.chains[1]], s.grasp, q0, s.settings).unwrap();
                    state = q0.map(JointState::at_rest);
                }
                let t = k as f64 * dt;
                let (a, m, e) = (traj.sample(t), traj.sample(t + 0.5 * dt), traj.sample(t + dt));
                let info = coord.step(&a, &m, &e, [&state[0], &state[1]], dt).unwrap();
                for (i, s) in state.iter_mut().enumerate() {
                    s.q.copy_from_slice(coord.command(i).q);
                    s.qd.copy_from_slice(coord.command(i).qd);
                }
                k += 1;
                black_box(info)
            })
        });
    }
    let mut group = c.benchmark_group("whole scenario");
    group.sample_size(20);
    for level in [Level::Velocity, Level::Acceleration, Level::Position] {
        group.bench_function(
            format!("paper-rmrc 10 s at 1 kHz, kinematic engine, {}", level.acronym()),
            |b| {
                let robot = humanoid::robot().unwrap();
                let scenario = Scenario::load("paper-rmrc").unwrap();
                let config = RunConfig::new(RunOptions::new(level), EngineKind::Kinematic);
                b.iter(|| {
                    let mut built = build(&robot, &scenario, &config).unwrap();
                    built.runner.advance(usize::MAX).unwrap();
                    black_box(built.runner.record().len())
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
