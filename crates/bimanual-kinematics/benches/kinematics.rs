//! Per-call cost of the kinematics of one humanoid arm (7 joints).
//!
//! `cargo bench -p bimanual-kinematics --bench kinematics`

use std::hint::black_box;

use bimanual_humanoid as humanoid;
use bimanual_kinematics::rng::SplitMix64;
use bimanual_kinematics::{IkOptions, IkSolver, JacobianFrame};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Const, SMatrix};

fn configs(n: usize) -> Vec<[f64; 7]> {
    let arm = humanoid::robot().unwrap().arm("left").unwrap().clone();
    let mut rng = SplitMix64::new(1);
    (0..n)
        .map(|_| {
            let mut q = [0.0; 7];
            for (i, v) in q.iter_mut().enumerate() {
                *v = rng.range(arm.lower()[i], arm.upper()[i]);
            }
            q
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let robot = humanoid::robot().unwrap();
    let arm = robot.arm("left").unwrap();
    let qs = configs(1024);
    let qds = configs(1024);
    let k = std::cell::Cell::new(0usize);
    let next = || {
        k.set((k.get() + 1) % 1024);
        k.get()
    };
    c.bench_function("fk", |b| b.iter(|| black_box(arm.fk(black_box(&qs[next()])).unwrap())));
    let mut j = SMatrix::<f64, 6, 7>::zeros();
    c.bench_function("fk+jacobian", |b| {
        b.iter(|| {
            let t = arm
                .jacobian_into(black_box(&qs[next()]), JacobianFrame::Base, &mut j)
                .unwrap();
            black_box((j[(0, 0)], t))
        })
    });
    let mut jd = SMatrix::<f64, 6, 7>::zeros();
    c.bench_function("jacobian_dot (with J)", |b| {
        b.iter(|| {
            let i = next();
            let t = arm
                .jacobian_dot_into(
                    black_box(&qs[i]),
                    black_box(&qds[i]),
                    JacobianFrame::Base,
                    &mut j,
                    &mut jd,
                )
                .unwrap();
            black_box((jd[(0, 0)], t))
        })
    });
    c.bench_function("bias_acceleration", |b| {
        b.iter(|| {
            let i = next();
            black_box(arm.bias_acceleration(black_box(&qs[i]), black_box(&qds[i])).unwrap())
        })
    });
    // IK: warm start one small joint step away (an RMPC control period), and cold start from 0.
    let mut solver = IkSolver::new(Const::<7>);
    let opts = IkOptions::default();
    let targets: Vec<_> = qs.iter().map(|q| arm.fk(q).unwrap()).collect();
    let warm: Vec<[f64; 7]> = qs.iter().map(|q| q.map(|v| (v * 0.999).clamp(-2.6, 2.6))).collect();
    let mut q = [0.0; 7];
    c.bench_function("ik warm start (1e-3 scale step)", |b| {
        b.iter(|| {
            let i = next();
            black_box(solver.solve(arm, &targets[i], &warm[i], &opts, &mut q).ok())
        })
    });
    c.bench_function("ik cold start (from q = 0)", |b| {
        b.iter(|| {
            let i = next();
            black_box(solver.solve(arm, &targets[i], &[0.0; 7], &opts, &mut q).ok())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
