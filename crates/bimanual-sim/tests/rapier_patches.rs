//! The changes to Rapier that only make it faster (third_party/PATCHES.md) must not change its
//! results: a 1.5 s paper-rmac run on the Rapier engine, first recorded before them
//! (`tests/data/rapier_reference_*.txt`, every 50th sample), is reproduced to 1e-12 (relative to
//! magnitudes above 1) in every joint angle, rate and torque, payload pose entry and hand wrench.
//! Patch by patch: user changes between steps still take effect (patch 4), the mass matrix by
//! blocks equals the dense form (patch 5), and the reusable LU solves like nalgebra's (patch 6).
//!
//! These runs take Rapier's semi-implicit velocity-product terms (`implicit_velocity_terms:
//! true`), as when they were recorded: the explicit form of patches 9 and 10, the engine's
//! default, changes the integrator and is checked against the oracles instead. A third
//! reference, recorded right after patch 10 with the engine's defaults then
//! (`rapier_reference_default.txt`: explicit terms, the weld by Gauss–Seidel at 8 iterations),
//! holds that path to the same 1e-12; a fourth, recorded with patch 11 and today's defaults
//! (`rapier_reference_direct.txt`: the weld solved directly), holds the default path from then
//! on. The direct solve itself is checked against converged Gauss–Seidel.
//!
//! The run includes bimanual's own control and feed-forward, so a change of their rounding
//! moves it too: the feed-forward's one-pass form (torques within 1.5e-16, relative, of the
//! two-pass form) moved it by up to 6e-9 after 1.5 s, which the stiff joint PD and the
//! unconverged welds amplify. The reference was therefore re-recorded with that change, right
//! after the patched engine (patches 1–9) had reproduced the previous recording bit for bit.
//!
//! Regenerate the reference only on purpose, for a change that is meant to alter the physics
//! or the rounding of bimanual's own loop, and only after checking the unchanged engine against
//! the old one: `BIMANUAL_WRITE_RAPIER_REFERENCE=1 cargo test -p bimanual-sim --test rapier_patches`.

use bimanual_humanoid as humanoid;
use bimanual_kinematics::control::Level;
use bimanual_sim::{PhysicsSettings, RapierEngine, RunOptions, Runner, Scenario, Setup};

/// Every recorded number of the first `steps` control periods of a 1.5 s paper-rmac run, in a
/// fixed order, with the scenario's physics settings as `adjust` leaves them.
fn run_with(steps: usize, adjust: impl Fn(&mut PhysicsSettings)) -> Vec<f64> {
    let robot = humanoid::robot().unwrap();
    let text = Scenario::load("paper-rmac")
        .unwrap()
        .source_text
        .replace("duration_s = 10.0", "duration_s = 1.5");
    let scenario = Scenario::parse(&text, "short").unwrap();
    let setup = Setup::new(&robot, &scenario, &RunOptions::new(Level::Acceleration)).unwrap();
    let mut settings = PhysicsSettings::for_scenario(&scenario);
    adjust(&mut settings);
    let engine = RapierEngine::from_robot(&setup, &robot, settings).unwrap();
    let mut runner = Runner::new(setup, Box::new(engine)).unwrap();
    runner.advance(steps).unwrap();
    let r = runner.into_record();
    // Every 50th sample (and the last) of each recorded quantity.
    let n = r.len();
    let mut out = Vec::new();
    for v in [
        &r.q,
        &r.qd,
        &r.payload_actual,
        &r.on_payload,
        &r.wrench_torso,
        &r.joint_torque,
    ] {
        let width = v.len() / n;
        for k in (0..n).filter(|k| k % 50 == 0 || *k == n - 1) {
            out.extend_from_slice(&v[k * width..(k + 1) * width]);
        }
    }
    out
}

/// The weld's solve of a reference run: Gauss–Seidel at 8 iterations, the engine's default
/// when the first three references were recorded, or direct (patch 11, the default since).
#[derive(Clone, Copy)]
enum Weld {
    GaussSeidel8,
    Direct,
}

/// The 1.5 s run of the references; `implicit` takes Rapier's semi-implicit velocity-product
/// terms, as when the first references were recorded.
fn run(single_multibody: bool, implicit: bool, weld: Weld) -> Vec<f64> {
    run_with(usize::MAX, |s| {
        s.single_multibody = single_multibody;
        s.implicit_velocity_terms = implicit;
        (s.direct_weld_solve, s.pgs_iterations) = match weld {
            Weld::GaussSeidel8 => (false, 8),
            Weld::Direct => (true, 1),
        };
    })
}

fn check(single_multibody: bool, implicit: bool, weld: Weld, file: &str) {
    let path = format!("{}/tests/data/{file}", env!("CARGO_MANIFEST_DIR"));
    let ours = run(single_multibody, implicit, weld);
    if std::env::var_os("BIMANUAL_WRITE_RAPIER_REFERENCE").is_some() {
        let text: Vec<String> = ours.iter().map(|x| format!("{x:e}")).collect();
        std::fs::write(&path, text.join(" ") + "\n").unwrap();
        return;
    }
    let reference: Vec<f64> = std::fs::read_to_string(&path)
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(ours.len(), reference.len());
    let worst = ours
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0f64, f64::max);
    assert!(worst <= 1e-12, "the run moved from its reference by {worst:.3e}");
}

#[test]
fn two_multibodies_reproduce_the_reference() {
    check(false, true, Weld::GaussSeidel8, "rapier_reference_two_multibodies.txt");
}

#[test]
fn one_multibody_reproduces_the_reference() {
    check(true, true, Weld::GaussSeidel8, "rapier_reference_one_multibody.txt");
}

/// The engine's default after patch 10: velocity-product terms explicit (patches 9 and 10),
/// two multibodies, the weld by Gauss–Seidel. Recorded after patch 10.
#[test]
fn the_explicit_engine_reproduces_its_reference() {
    check(false, false, Weld::GaussSeidel8, "rapier_reference_default.txt");
}

/// The engine's default since patch 11: as above with the weld solved directly. Recorded
/// with patch 11, so it guards later changes on the path runs take by default.
#[test]
fn the_default_engine_reproduces_its_reference() {
    check(false, false, Weld::Direct, "rapier_reference_direct.txt");
}

/// Patch 11: the direct solve is the point Gauss–Seidel converges to. With enough iterations
/// of both kinds (the biased pass and the stabilization pass after the position update) the
/// Gauss–Seidel run reproduces the direct one; at the old default of 8 and 1 it stays apart by
/// up to 1.8e-2 N·m over the 1.5 s run (the one stabilization sweep leaves part of the
/// position correction's velocity).
#[test]
fn the_direct_weld_solve_is_converged_gauss_seidel() {
    // On two multibodies (the weld's rows act on both arms' joints) and on one (the rows are
    // relative Jacobians of one arm-pair multibody). 1.5e-11 measured.
    for single in [false, true] {
        let direct = run_with(300, |s| {
            s.single_multibody = single;
            (s.direct_weld_solve, s.pgs_iterations) = (true, 1);
        });
        let converged = run_with(300, |s| {
            s.single_multibody = single;
            (s.direct_weld_solve, s.pgs_iterations, s.stabilization_iterations) = (false, 400, 400);
        });
        let worst = direct
            .iter()
            .zip(&converged)
            .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
            .fold(0.0f64, f64::max);
        assert!(
            worst <= 1e-10,
            "single multibody {single}: direct and converged Gauss–Seidel differ by {worst:.3e}"
        );
    }
    let direct_defaults = run_with(300, |_| {});
    let direct = run_with(300, |s| (s.direct_weld_solve, s.pgs_iterations) = (true, 1));
    assert_eq!(direct, direct_defaults, "the direct solve with one pass is the default");
}

/// A two-link pendulum on a fixed base, as one Rapier multibody, stepped by a bare pipeline.
struct Pendulum {
    pipeline: rapier3d_f64::prelude::PhysicsPipeline,
    params: rapier3d_f64::prelude::IntegrationParameters,
    islands: rapier3d_f64::prelude::IslandManager,
    broad_phase: rapier3d_f64::prelude::DefaultBroadPhase,
    narrow_phase: rapier3d_f64::prelude::NarrowPhase,
    bodies: rapier3d_f64::prelude::RigidBodySet,
    colliders: rapier3d_f64::prelude::ColliderSet,
    impulse_joints: rapier3d_f64::prelude::ImpulseJointSet,
    multibody_joints: rapier3d_f64::prelude::MultibodyJointSet,
    soft_bodies: rapier3d_f64::prelude::SoftBodySet,
    ccd: rapier3d_f64::prelude::CCDSolver,
    root: rapier3d_f64::prelude::RigidBodyHandle,
    links: Vec<rapier3d_f64::prelude::RigidBodyHandle>,
    joint: rapier3d_f64::prelude::MultibodyJointHandle,
}

impl Pendulum {
    fn new() -> Pendulum {
        use rapier3d_f64::prelude::*;
        let mut bodies = RigidBodySet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let base = bodies.insert(RigidBodyBuilder::fixed().build());
        let mut parent = base;
        let mut links = Vec::new();
        let mut joint = None;
        for (i, axis) in [Vector::X, Vector::Y].into_iter().enumerate() {
            let mp = MassProperties::with_inertia_matrix(
                Vector::new(0.0, 0.1, -0.2),
                1.0 + i as f64,
                nalgebra::Matrix3::new(0.02, 0.001, 0.0, 0.001, 0.03, 0.002, 0.0, 0.002, 0.04).into(),
            );
            let body = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .additional_mass_properties(mp)
                    .can_sleep(false)
                    .build(),
            );
            let j = RevoluteJointBuilder::new(axis)
                .local_anchor1(Vector::new(0.0, 0.0, if i == 0 { 0.0 } else { -0.4 }))
                .build();
            let h = multibody_joints.insert(parent, body, j, true).unwrap();
            joint.get_or_insert(h);
            links.push(body);
            parent = body;
        }
        Pendulum {
            pipeline: PhysicsPipeline::new(),
            params: IntegrationParameters::default(),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            root: base,
            links,
            joint: joint.unwrap(),
        }
    }

    fn step(&mut self, n: usize) {
        for _ in 0..n {
            self.pipeline.step(
                rapier3d_f64::prelude::Vector::new(0.0, 0.0, -9.81),
                &self.params,
                &mut self.islands,
                &mut self.broad_phase,
                &mut self.narrow_phase,
                &mut self.bodies,
                &mut self.colliders,
                &mut self.impulse_joints,
                &mut self.multibody_joints,
                &mut self.soft_bodies,
                &mut self.ccd,
                &(),
                &(),
            );
        }
    }

    fn multibody(&mut self) -> &mut rapier3d_f64::prelude::Multibody {
        self.multibody_joints.get_mut(self.joint).unwrap().0
    }

    /// Every link's pose and velocity, in a fixed order.
    fn state(&self) -> Vec<f64> {
        let mut out = Vec::new();
        for &h in &self.links {
            let b = &self.bodies[h];
            let (p, r, v, w) = (b.translation(), b.rotation(), b.linvel(), b.angvel());
            out.extend([p.x, p.y, p.z, r.x, r.y, r.z, r.w, v.x, v.y, v.z, w.x, w.y, w.z]);
        }
        out
    }
}

/// A named change to a pendulum between steps.
type Edit = (&'static str, fn(&mut Pendulum));

#[test]
fn user_changes_to_a_multibody_between_steps_take_effect_as_before_the_kinematics_skip() {
    // Patch 4 skips the start-of-step forward kinematics when nothing it reads has changed. A
    // change of joint coordinates, of a joint frame or of the root body's pose between steps
    // must still reach the next step's dynamics exactly as when forward kinematics ran at the
    // start of every step: here as when the user runs it right after the change (which the
    // skip then finds unchanged).
    let edits: [Edit; 3] = [
        ("joint coordinates", |p| {
            p.multibody().link_mut(2).unwrap().joint.apply_displacement(&[0.5])
        }),
        ("a joint frame", |p| {
            p.multibody().link_mut(1).unwrap().joint.data.local_frame1.translation.y += 0.1;
        }),
        ("the root body's pose", |p| {
            let root = p.root;
            let mut pose = *p.bodies[root].position();
            pose.translation.x += 0.2;
            p.bodies[root].set_position(pose, true);
        }),
    ];
    for (what, edit) in edits {
        let [mut changed, mut refreshed, mut untouched] = [Pendulum::new(), Pendulum::new(), Pendulum::new()];
        for p in [&mut changed, &mut refreshed, &mut untouched] {
            p.step(20);
        }
        edit(&mut changed);
        edit(&mut refreshed);
        let bodies = &refreshed.bodies;
        refreshed
            .multibody_joints
            .get_mut(refreshed.joint)
            .unwrap()
            .0
            .forward_kinematics(bodies, true);
        for p in [&mut changed, &mut refreshed, &mut untouched] {
            p.step(20);
        }
        let (a, b, c) = (changed.state(), refreshed.state(), untouched.state());
        assert_eq!(a, b, "{what}: the change reached the dynamics differently");
        let moved = a.iter().zip(&c).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(moved > 1e-3, "{what}: the change had no effect ({moved})");
    }
}

#[test]
fn the_reusable_lu_solves_bit_for_bit_like_nalgebras() {
    // Patch 6 replaces `nalgebra::LU` for the mass matrices: the same elimination and solve in
    // reused storage. On random square matrices (with ties between pivot candidates, an all-zero
    // column and sizes that change between factorisations, as when a multibody's DoF count
    // does), every solution and the singularity flag must equal nalgebra's bit for bit.
    use nalgebra::DMatrix;
    use rapier3d_f64::dynamics::ReusableLu;
    let mut rng = bimanual_kinematics::rng::SplitMix64::new(6);
    let mut lu = ReusableLu::default();
    // (No 0 × 0: nalgebra's triangular solves, which both call, do not take one.)
    for (case, n) in [1usize, 2, 7, 7, 14, 3, 14, 1, 5, 6].into_iter().enumerate() {
        let mut m = DMatrix::from_fn(n, n, |_, _| rng.range(-1.0, 1.0));
        if n >= 2 && case % 2 == 0 {
            // Two pivot candidates of equal size, and (case 4 on) a column of zeros.
            m[(1, 0)] = -m[(0, 0)];
            if case >= 4 {
                m.column_mut(n - 1).fill(0.0);
            }
        }
        let b = DMatrix::from_fn(n, 3, |_, _| rng.range(-1.0, 1.0));
        lu.factor(&m);
        let (mut ours, mut theirs) = (b.clone(), b.clone());
        let ok_ours = lu.solve_mut(&mut ours);
        let ok_theirs = nalgebra::LU::new(m.clone()).solve_mut(&mut theirs);
        assert_eq!(ok_ours, ok_theirs, "case {case} (n = {n}): singularity flag");
        let same = ours.iter().zip(theirs.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "case {case} (n = {n}): {ours} against {theirs}");
    }
}

#[test]
fn the_mass_matrix_by_blocks_is_bit_for_bit_the_dense_quadform() {
    // Patch 5 forms each body's Jᵀ·M·J from its block-diagonal mass matrix. The mass matrix
    // assembled here the way Rapier did before it (each link's dense 6 × 6 body mass matrix
    // through nalgebra's `quadform`, over the columns the link reaches), then factored by
    // nalgebra, must give bit for bit the inverse diagonal Rapier reports, at several moving
    // configurations of the pendulum.
    use nalgebra::{DMatrix, DVector, Matrix3, Matrix6};
    use rapier3d_f64::utils::AngularInertiaOps;
    let mut p = Pendulum::new();
    for _ in 0..5 {
        p.step(15);
        let bodies = &p.bodies;
        let mb = p.multibody_joints.get_mut(p.joint).unwrap().0;
        let reported = mb.dof_inverse_inertia(bodies);
        let n = mb.ndofs();
        let mut m = DMatrix::<f64>::zeros(n, n);
        for id in 0..mb.num_links() {
            let link = mb.link(id).unwrap();
            let k = link.assembly_id() + link.joint().ndofs();
            if k == 0 {
                continue;
            }
            let props = bodies[link.rigid_body_handle()].mass_properties();
            let (mass, inertia): (_, Matrix3<f64>) = (
                props.effective_mass(),
                props.effective_angular_inertia().into_matrix().into(),
            );
            let mut dense = Matrix6::<f64>::zeros();
            (dense[(0, 0)], dense[(1, 1)], dense[(2, 2)]) = (mass.x, mass.y, mass.z);
            dense.fixed_view_mut::<3, 3>(3, 3).copy_from(&inertia);
            let j = mb.body_jacobian(id).columns(0, k);
            m.view_mut((0, 0), (k, k)).quadform(1.0, &dense, &j, 1.0);
        }
        for i in 0..n {
            m[(i, i)] += mb.armature()[i];
        }
        let lu = nalgebra::LU::new(m);
        let expected = DVector::from_fn(n, |i, _| {
            let mut e = DVector::zeros(n);
            e[i] = 1.0;
            lu.solve_mut(&mut e);
            e[i]
        });
        let same = reported
            .iter()
            .zip(expected.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "diag(M⁻¹) {reported} against {expected}");
    }
}

#[test]
fn without_implicit_velocity_terms_the_constraints_matrix_serves_the_free_motion() {
    // Patch 10: with neither the Coriolis nor the gyroscopic term implicit, the free-motion
    // matrix is the constraints' one, so it is built and factored once. From rest every
    // velocity-product term is exactly zero, so the first step must be bit for bit the step of
    // the two-matrix path (with its joint springs and damping, which both matrices carry);
    // once the links move, the semi-implicit terms make the two forms differ, slightly.
    let make = |implicit: bool| {
        let mut p = Pendulum::new();
        p.params.implicit_multibody_coriolis = implicit;
        p.params.implicit_multibody_gyroscopic = implicit;
        // One substep, so that the whole first step starts from rest.
        p.params.num_solver_iterations = 1;
        let mb = p.multibody();
        for (link, k) in [(1usize, 40.0), (2, 25.0)] {
            mb.link_mut(link).unwrap().joint.set_spring(3, k, 0.3);
        }
        mb.damping_mut()[0] = 0.5;
        mb.damping_mut()[1] = 0.2;
        p
    };
    let [mut explicit, mut implicit] = [make(false), make(true)];
    explicit.step(1);
    implicit.step(1);
    assert_eq!(explicit.state(), implicit.state(), "the first step from rest differs");
    explicit.step(300);
    implicit.step(300);
    let (a, b) = (explicit.state(), implicit.state());
    let apart = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    // Measured: 9.4e-4 (m, rad/s, quaternion entries) after 5 s at Rapier's default 60 Hz.
    assert!(apart > 0.0 && apart < 2e-3, "the forms are {apart} apart");
}
