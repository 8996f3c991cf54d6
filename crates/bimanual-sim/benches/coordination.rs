//! Cost of one coordinated control step for both arms (trajectory sample, closed-chain
//! resolution, both controllers) and of a whole 10 s scenario at 1 kHz on the kinematic engine.
//!
//! `cargo bench -p bimanual-sim --bench coordination`

use std::hint::black_box;

use bimanual_humanoid as humanoid;
use bimanual_kinematics::closed_chain::Grasp;
use bimanual_kinematics::control::{ControlSettings, Level};
use bimanual_kinematics::coordination::{Coordinator, JointState};
use bimanual_kinematics::se3::Pose;
use bimanual_kinematics::trajectory::{OrientationPath, QuinticPose};
use bimanual_kinematics::{Chain, DhConvention, DhRow};
use bimanual_sim::{EngineKind, RunConfig, RunOptions, Scenario, Setup, build};
use criterion::{Criterion, criterion_group, criterion_main};

fn setup(level: Level) -> Setup {
    let robot = humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    Setup::new(&robot, &scenario, &RunOptions::new(level)).unwrap()
}

/// A UR5 (6 joints, its published D-H table) with its base at `y` (m) in the root frame.
fn ur5(y: f64) -> Chain {
    use std::f64::consts::FRAC_PI_2;
    let row = |a: f64, alpha: f64, d: f64| DhRow {
        a,
        alpha,
        d,
        theta0: 0.0,
    };
    let rows = [
        row(0.0, FRAC_PI_2, 0.089159),
        row(-0.425, 0.0, 0.0),
        row(-0.39225, 0.0, 0.0),
        row(0.0, FRAC_PI_2, 0.10915),
        row(0.0, -FRAC_PI_2, 0.09465),
        row(0.0, 0.0, 0.0823),
    ];
    Chain::from_dh(
        &rows,
        DhConvention::Standard,
        Pose::translation(0.0, y, 0.0),
        Pose::identity(),
        None,
    )
    .unwrap()
}

/// The coordinated step on two 6-joint arms (no null space): a 50 mm lift over 4 s.
fn bench_six_joints(c: &mut Criterion) {
    let chains = [ur5(0.35), ur5(-0.35)];
    let q0 = [[0.3, -1.4, 1.6, -0.2, 1.3, 0.3], [-0.3, -1.4, 1.6, -0.2, 1.8, 0.3]];
    let hands = [chains[0].fk(&q0[0]).unwrap(), chains[1].fk(&q0[1]).unwrap()];
    let mid = 0.5 * (hands[0].translation.vector + hands[1].translation.vector);
    let start = Pose::translation(mid.x, mid.y, mid.z);
    let end = Pose::translation(mid.x, mid.y, mid.z + 0.05);
    let traj = QuinticPose::new(start, end, 4.0, OrientationPath::EulerXyz, None).unwrap();
    let grasp = Grasp::from_poses(&start, &hands);
    let dt = 1e-3;
    let n = 4000;
    for level in [Level::Velocity, Level::Acceleration, Level::Position] {
        let settings = ControlSettings::new(level);
        let fresh = || Coordinator::new([&chains[0], &chains[1]], grasp, [&q0[0], &q0[1]], settings).unwrap();
        let mut coord = fresh();
        let mut state = [JointState::at_rest(&q0[0]), JointState::at_rest(&q0[1])];
        let mut k = 0usize;
        c.bench_function(
            &format!("coordinated step, both arms, {}, 6-joint UR5", level.acronym()),
            |b| {
                b.iter(|| {
                    if k == n {
                        k = 0;
                        coord = fresh();
                        state = [JointState::at_rest(&q0[0]), JointState::at_rest(&q0[1])];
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
            },
        );
    }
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

criterion_group!(benches, bench, bench_six_joints);
criterion_main!(benches);
