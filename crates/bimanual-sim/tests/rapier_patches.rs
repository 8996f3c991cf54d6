//! The changes to Rapier that only make it faster (third_party/PATCHES.md) must not change its
//! results: a 1.5 s paper-rmac run on the Rapier engine, first recorded before them
//! (`tests/data/rapier_reference_*.txt`, every 50th sample), is reproduced to 1e-12 (relative to
//! magnitudes above 1) in every joint angle, rate and torque, payload pose entry and hand wrench.
//! Patch by patch: user changes between steps still take effect (patch 4), the mass matrix by
//! blocks equals the dense form (patch 5), the reusable LU solves like nalgebra's (patch 6), and
//! on bare Rapier worlds the direct solve of a multibody joint's rows (patch 11) is converged
//! Gauss–Seidel, and Gauss–Seidel itself, bit for bit, where a weld's rows are redundant.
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
//! All four were re-recorded once more for the same reason when the inverse dynamics came to
//! take the links' moments in axis frames (up to 5.7e-9 after 1.5 s), right after the engine
//! with patch 11 had reproduced them.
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
    let worst = apart(&ours, &reference);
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
        let worst = apart(&direct, &converged);
        assert!(
            worst <= 1e-10,
            "single multibody {single}: direct and converged Gauss–Seidel differ by {worst:.3e}"
        );
    }
    let direct_defaults = run_with(300, |_| {});
    let direct = run_with(300, |s| (s.direct_weld_solve, s.pgs_iterations) = (true, 1));
    assert_eq!(direct, direct_defaults, "the direct solve with one pass is the default");
}

/// A two-link pendulum on a fixed base, as one Rapier multibody, stepped by a bare pipeline
/// (or, from [`Pendulum::chain`], a longer chain of revolute links; more bodies, chains and
/// impulse joints can be added).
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

/// A chain link: its revolute joint's axis and the joint's anchor on the parent link.
type ChainLink = (rapier3d_f64::prelude::Vector, rapier3d_f64::prelude::Vector);

impl Pendulum {
    fn new() -> Pendulum {
        use rapier3d_f64::prelude::Vector;
        Pendulum::chain(&[(Vector::X, Vector::ZERO), (Vector::Y, Vector::new(0.0, 0.0, -0.4))])
    }

    /// A chain of revolute links on a fixed base, as one multibody.
    fn chain(chain: &[ChainLink]) -> Pendulum {
        use rapier3d_f64::prelude::*;
        let mut bodies = RigidBodySet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let base = bodies.insert(RigidBodyBuilder::fixed().build());
        let mut links = Vec::new();
        let joint = add_chain(&mut bodies, &mut multibody_joints, base, chain, &mut links);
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
            joint,
        }
    }

    /// A chain appended to `parent` (of this multibody, or a new fixed base for a second one);
    /// its links are appended to `links`.
    fn add_chain(&mut self, parent: rapier3d_f64::prelude::RigidBodyHandle, chain: &[ChainLink]) {
        add_chain(
            &mut self.bodies,
            &mut self.multibody_joints,
            parent,
            chain,
            &mut self.links,
        );
    }

    /// A body's pose as the next step starts from it (a link's from the forward kinematics).
    fn pose(&mut self, body: rapier3d_f64::prelude::RigidBodyHandle) -> rapier3d_f64::prelude::Pose {
        let Some(link) = self.multibody_joints.rigid_body_link(body).copied() else {
            return *self.bodies[body].position();
        };
        let mb = self.multibody_joints.get_multibody_mut(link.multibody).unwrap();
        mb.forward_kinematics(&self.bodies, true);
        *mb.link(link.id).unwrap().local_to_world()
    }

    /// Joins `body2` to `body1` by an impulse joint whose frames coincide where the bodies are
    /// now (a fixed joint: a weld, six rows).
    fn join(
        &mut self,
        body1: rapier3d_f64::prelude::RigidBodyHandle,
        body2: rapier3d_f64::prelude::RigidBodyHandle,
        joint: impl Into<rapier3d_f64::prelude::GenericJoint>,
    ) -> rapier3d_f64::prelude::ImpulseJointHandle {
        use rapier3d_f64::prelude::*;
        let mut joint = joint.into();
        let frame1 = Pose::new(Vector::new(0.03, -0.02, -0.1), Vector::new(0.1, 0.2, -0.3));
        let frame2 = self.pose(body2).inverse() * self.pose(body1) * frame1;
        joint.set_local_frame1(frame1).set_local_frame2(frame2);
        self.impulse_joints.insert(body1, body2, joint, true)
    }

    fn weld(
        &mut self,
        body1: rapier3d_f64::prelude::RigidBodyHandle,
        body2: rapier3d_f64::prelude::RigidBodyHandle,
    ) -> rapier3d_f64::prelude::ImpulseJointHandle {
        self.join(body1, body2, rapier3d_f64::prelude::FixedJointBuilder::new())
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

/// Appends a chain of revolute links to `parent` (masses 1, 2, 3… kg, the same offset centre
/// of mass and inertia); returns the first joint.
fn add_chain(
    bodies: &mut rapier3d_f64::prelude::RigidBodySet,
    multibody_joints: &mut rapier3d_f64::prelude::MultibodyJointSet,
    mut parent: rapier3d_f64::prelude::RigidBodyHandle,
    chain: &[ChainLink],
    links: &mut Vec<rapier3d_f64::prelude::RigidBodyHandle>,
) -> rapier3d_f64::prelude::MultibodyJointHandle {
    use rapier3d_f64::prelude::*;
    let mut joint = None;
    for (i, &(axis, anchor)) in chain.iter().enumerate() {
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
        let j = RevoluteJointBuilder::new(axis).local_anchor1(anchor).build();
        let h = multibody_joints.insert(parent, body, j, true).unwrap();
        joint.get_or_insert(h);
        links.push(body);
        parent = body;
    }
    joint.unwrap()
}

/// Steps three pendulums 20 steps, applies `edit` to two of them, runs forward kinematics by
/// hand on one of those (what a step did before the skips), steps all three 20 more, requires
/// the two edited ones to be equal bit for bit and returns how far the edit moved them from the
/// untouched one.
fn edit_between_steps(what: &str, edit: fn(&mut Pendulum)) -> f64 {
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
    a.iter().zip(&c).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// A named change to a pendulum between steps.
type Edit = (&'static str, fn(&mut Pendulum));

/// A named change to a pendulum between steps, and whether it changes the motion.
type EditWithEffect = (&'static str, fn(&mut Pendulum), bool);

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
        let moved = edit_between_steps(what, edit);
        assert!(moved > 1e-3, "{what}: the change had no effect ({moved})");
    }
}

#[test]
fn user_changes_to_velocities_between_steps_take_effect_as_before_the_velocity_skip() {
    // Patch 16 skips the start-of-step velocity propagation when the end-of-step writeback
    // already computed it from the same inputs. A change of joint velocities, of a link body's
    // velocity or of a link's mass between steps must reach the next step exactly as when the
    // propagation ran at the start of every step: here as when forward kinematics, which
    // invalidates the writeback's record, runs right after the change.
    let edits: [EditWithEffect; 3] = [
        (
            "joint velocities",
            |p| p.multibody().generalized_velocity_mut()[1] += 0.7,
            true,
        ),
        // Rapier overwrites a link body's velocity from the joint velocities: no effect, but
        // the skip must not keep the user's value either (the angular one enters the
        // velocity-product forces).
        (
            "a link body's velocity",
            |p| {
                let link = p.links[1];
                p.bodies[link].set_angvel(rapier3d_f64::prelude::Vector::new(0.3, -0.2, 0.1), true)
            },
            false,
        ),
        (
            "a link's mass",
            |p| {
                let link = p.links[0];
                p.bodies[link].set_additional_mass(3.0, true)
            },
            true,
        ),
    ];
    for (what, edit, has_effect) in edits {
        let moved = edit_between_steps(what, edit);
        if has_effect {
            assert!(moved > 1e-3, "{what}: the change had no effect ({moved})");
        } else {
            assert_eq!(moved, 0.0, "{what}: the change had an effect ({moved})");
        }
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
fn after_a_step_the_links_move_as_their_joints_do() {
    // Patch 15: after a step, each link's body velocity is its Jacobian times the multibody's
    // final joint velocities, at one substep and at several. Before it, the links kept the
    // velocities of the start of the step's last substep (measured here: 8.7e-2 m/s or rad/s
    // apart while the pendulum swings).
    for substeps in [1, 3] {
        let mut p = Pendulum::chain(&arm(4, 0, 1.0));
        p.params.num_solver_iterations = substeps;
        let mut worst = 0.0f64;
        for _ in 0..20 {
            p.step(3);
            let ids: Vec<_> = p
                .links
                .iter()
                .map(|&h| p.multibody_joints.rigid_body_link(h).unwrap().id)
                .collect();
            let mb = p.multibody();
            let v = mb.generalized_velocity().into_owned();
            let expected: Vec<_> = ids.iter().map(|&id| mb.body_jacobian(id) * &v).collect();
            for (k, &h) in p.links.iter().enumerate() {
                let (body, id) = (&p.bodies[h], k);
                let (lin, ang) = (body.linvel(), body.angvel());
                let got = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
                for (g, e) in got.iter().zip(expected[id].iter()) {
                    worst = worst.max((g - e).abs());
                }
            }
        }
        assert!(
            worst <= 1e-12,
            "{substeps} substep(s): link velocities {worst:.3e} from J·q̇"
        );
    }
}

#[test]
fn the_substeps_mean_state_is_the_mean_of_their_end_states() {
    // Patch 17: after a step of n substeps, a DoF's mean state is the mean of the states its
    // substeps ended at; here those of n steps of dt/n with one substep each, which a sprung,
    // damped pendulum takes through the same states.
    let sprung = |substeps: usize, dt: f64| {
        let mut p = Pendulum::new();
        p.params.dt = dt;
        p.params.num_solver_iterations = substeps;
        for (i, rest) in [(0, 0.3), (1, -0.2)] {
            p.multibody().link_mut(i + 1).unwrap().joint.set_spring(3, 40.0, rest);
        }
        p.multibody().damping_mut().fill(0.5);
        p
    };
    let n = 3;
    let (mut whole, mut split) = (sprung(n, 0.01), sprung(1, 0.01 / n as f64));
    let mut worst = 0.0f64;
    for _ in 0..30 {
        whole.step(1);
        let mut sums = [[0.0; 2]; 2];
        for _ in 0..n {
            split.step(1);
            let mb = split.multibody();
            for (dof, sum) in sums.iter_mut().enumerate() {
                let (q, v) = mb.substep_mean_state(dof).unwrap();
                sum[0] += q / n as f64;
                sum[1] += v / n as f64;
            }
        }
        let mb = whole.multibody();
        for (dof, sum) in sums.iter().enumerate() {
            let (q, v) = mb.substep_mean_state(dof).unwrap();
            worst = worst.max((q - sum[0]).abs()).max((v - sum[1]).abs());
        }
    }
    assert!(worst <= 1e-12, "substeps' mean state {worst:.3e} from the split steps'");
    // The mean is not the end state (which a torque read after the step used).
    let mb = whole.multibody();
    let (end_q, end_v) = (mb.link(1).unwrap().joint().coords()[3], mb.generalized_velocity()[0]);
    let (mean_q, mean_v) = mb.substep_mean_state(0).unwrap();
    assert!(
        (end_q - mean_q).abs() > 1e-5 && (end_v - mean_v).abs() > 1e-4,
        "{end_q} {mean_q} {end_v} {mean_v}"
    );
    // And one substep's mean state is its end state.
    let mb = split.multibody();
    let end = mb.generalized_velocity()[1];
    assert_eq!(mb.substep_mean_state(1).unwrap().1, end);
    assert_eq!(mb.substep_mean_state(2), None);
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

/// A revolute chain hanging from its parent: axes X, Y, Z in turn from `first_axis`, each
/// joint 0.25 m below its parent's and a little aside, towards `side` (so that six of them are
/// not degenerate for a weld); with `side` 0, the first joint at the parent's origin.
fn arm(n: usize, first_axis: usize, side: f64) -> Vec<ChainLink> {
    use rapier3d_f64::prelude::Vector;
    (0..n)
        .map(|i| {
            let axis = [Vector::X, Vector::Y, Vector::Z][(first_axis + i) % 3];
            let anchor = Vector::new(0.04, side * (0.05 + 0.02 * i as f64), -0.25);
            (axis, if i == 0 && side == 0.0 { Vector::ZERO } else { anchor })
        })
        .collect()
}

/// A bare Rapier world with impulse joints (welds) on multibodies, and those joints.
type Joined = (Pendulum, Vec<rapier3d_f64::prelude::ImpulseJointHandle>);

/// A world's description and its builder.
type NamedWorld = (&'static str, fn() -> Joined);

/// The pendulum's last link welded to the fixed ground: six rows on two DoF.
fn pendulum_welded_to_the_ground() -> Joined {
    let mut p = Pendulum::new();
    let weld = p.weld(p.root, p.links[1]);
    (p, vec![weld])
}

/// The pendulum's last link welded to its first: six rows, relative Jacobians within one
/// multibody, on one DoF.
fn pendulum_welded_to_itself() -> Joined {
    let mut p = Pendulum::new();
    let weld = p.weld(p.links[0], p.links[1]);
    (p, vec![weld])
}

/// A free rigid body (not a multibody link) near the pendulum's last link, which `joint` joins
/// to it.
fn pendulum_holding_a_free_body(joint: rapier3d_f64::prelude::GenericJoint) -> Joined {
    use rapier3d_f64::prelude::*;
    let mut p = Pendulum::new();
    let at = p.pose(p.links[1]) * Pose::from_translation(Vector::new(0.1, 0.05, -0.3));
    let mp = MassProperties::with_inertia_matrix(
        Vector::new(0.02, -0.01, 0.03),
        1.5,
        nalgebra::Matrix3::new(0.03, 0.002, 0.001, 0.002, 0.02, 0.0, 0.001, 0.0, 0.025).into(),
    );
    let body = p.bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(at)
            .additional_mass_properties(mp)
            .can_sleep(false)
            .build(),
    );
    let joint = p.join(p.links[1], body, joint);
    (p, vec![joint])
}

/// The pendulum's last link welded to a free body: the body's side of the rows is a rigid
/// body's six velocities.
fn pendulum_welded_to_a_free_body() -> Joined {
    pendulum_holding_a_free_body(rapier3d_f64::prelude::FixedJointBuilder::new().build().into())
}

/// The free body on a hinge with a motor and a limit that gravity reaches: the five locked
/// rows form a block between the motor's row and the limit's, which (bounded) stay row by row.
fn pendulum_hinged_to_a_free_body() -> Joined {
    use rapier3d_f64::prelude::*;
    let hinge = RevoluteJointBuilder::new(Vector::new(0.6, 0.0, 0.8))
        .limits([-0.02, 0.02])
        .motor_velocity(0.3, 0.5)
        .motor_max_force(0.002)
        .build();
    pendulum_holding_a_free_body(hinge.into())
}

/// Two 4-DoF arms, two multibodies, welded hand to hand (as bimanual's arms by the payload).
fn two_arms_welded_together() -> Joined {
    use rapier3d_f64::prelude::*;
    let mut p = Pendulum::chain(&arm(4, 0, 1.0));
    let at = Vector::new(0.3, 0.6, 0.1);
    let base = p.bodies.insert(RigidBodyBuilder::fixed().translation(at).build());
    p.add_chain(base, &arm(4, 0, 1.0));
    let weld = p.weld(p.links[3], p.links[7]);
    (p, vec![weld])
}

/// One multibody: a link swinging from the base with two 4-DoF branches, their tips welded
/// together (a loop within the multibody: the rows are relative Jacobians over the eight
/// branch joints, as in bimanual's single-multibody form).
fn branches_welded_together() -> Joined {
    let mut p = Pendulum::chain(&arm(1, 0, 0.0));
    let trunk = p.links[0];
    p.add_chain(trunk, &arm(4, 1, 1.0));
    p.add_chain(trunk, &arm(4, 2, -1.0));
    let weld = p.weld(p.links[4], p.links[8]);
    (p, vec![weld])
}

/// A 7-DoF arm's last link welded to the fixed ground: one self-motion left, and a weld matrix
/// ill-conditioned enough that Gauss–Seidel needs thousands of iterations.
fn arm_welded_to_the_ground() -> Joined {
    let mut p = Pendulum::chain(&arm(7, 0, 1.0));
    let weld = p.weld(p.root, p.links[6]);
    (p, vec![weld])
}

/// Every link's pose and velocity and every joint's reported impulses (locked axes, motors,
/// limits: the step's, summed over its substeps by patch 1), after each of `steps` steps of the
/// world `build` makes, with the multibody joints solved `direct`ly (patch 11) or not, and
/// `passes` biased and as many unbiased solver passes per substep.
fn joined_run(build: fn() -> Joined, direct: bool, passes: usize, steps: usize) -> Vec<f64> {
    let (mut p, joints) = build();
    p.params.direct_multibody_joint_solve = direct;
    p.params.num_internal_pgs_iterations = passes;
    p.params.num_internal_stabilization_iterations = passes;
    let mut out = Vec::new();
    for _ in 0..steps {
        p.step(1);
        out.extend(p.state());
        for &j in &joints {
            let joint = p.impulse_joints.get(j).unwrap();
            out.extend(joint.impulses.iter());
            out.extend(joint.data.motors.iter().map(|m| m.impulse));
            out.extend(joint.data.limits.iter().map(|l| l.impulse));
        }
    }
    out
}

/// The largest difference of two runs, relative to magnitudes above 1.
fn apart(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0f64, f64::max)
}

#[test]
fn a_singular_weld_is_solved_row_by_row_as_without_the_direct_solve() {
    // Patch 11: a weld's six rows on fewer than six DoF make a singular matrix, which the
    // block solve leaves to Gauss–Seidel: the run with `direct_multibody_joint_solve` must
    // then be the run without it, bit for bit (and finite), the weld loaded by gravity.
    let worlds: [NamedWorld; 2] = [
        ("to the ground, two DoF", pendulum_welded_to_the_ground),
        ("to itself, one DoF", pendulum_welded_to_itself),
    ];
    for (what, build) in worlds {
        for passes in [1, 3] {
            let direct = joined_run(build, true, passes, 60);
            let rows = joined_run(build, false, passes, 60);
            assert!(direct.iter().all(|x| x.is_finite()), "{what}: not finite");
            let same = direct.iter().zip(&rows).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "{what}, {passes} passes: the direct run differs by {:.3e}",
                apart(&direct, &rows)
            );
            let impulse = direct[direct.len() - 18..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(impulse > 1e-5, "{what}: the weld carries nothing ({impulse})");
        }
    }
}

#[test]
fn the_direct_joint_solve_is_converged_gauss_seidel_on_a_bare_world() {
    // Patch 11 on a bare Rapier world: one biased and one stabilization pass of the direct
    // solve must give the run Gauss–Seidel converges to (500 passes of each kind), where one
    // pass of each by Gauss–Seidel stays apart (so the blocks were used): on a weld to a free
    // rigid body, a weld between two multibodies and one closing a loop within a multibody.
    // Measured: 5.4e-14, 5.2e-13 and 2.0e-12 from converged Gauss–Seidel; one Gauss–Seidel
    // pass 2.1e-2, 2.4e-2 and 7.0e-2 from it.
    let worlds: [NamedWorld; 3] = [
        ("a weld to a free body", pendulum_welded_to_a_free_body),
        ("two arms welded together", two_arms_welded_together),
        ("a loop within one multibody", branches_welded_together),
    ];
    for (what, build) in worlds {
        let direct = joined_run(build, true, 1, 60);
        let converged = joined_run(build, false, 500, 60);
        let one_pass = joined_run(build, false, 1, 60);
        let (worst, unconverged) = (apart(&direct, &converged), apart(&one_pass, &converged));
        assert!(
            worst <= 1e-10,
            "{what}: direct and converged Gauss–Seidel differ by {worst:.3e}"
        );
        assert!(
            unconverged >= 1e-3,
            "{what}: one Gauss–Seidel pass is already {unconverged:.3e} away"
        );
    }
    // An ill-conditioned weld (a 7-DoF arm's hand to the ground), where Gauss–Seidel needs
    // 10 000 passes; more passes only repeat the exact solve. Measured: 2.4e-9 and 5.3e-13.
    let direct = joined_run(arm_welded_to_the_ground, true, 1, 3);
    let converged = joined_run(arm_welded_to_the_ground, false, 10_000, 3);
    let repeated = joined_run(arm_welded_to_the_ground, true, 5, 3);
    let (worst, again) = (apart(&direct, &converged), apart(&direct, &repeated));
    assert!(
        worst <= 1e-8,
        "the 7-DoF arm: direct and converged Gauss–Seidel differ by {worst:.3e}"
    );
    assert!(
        again <= 1e-11,
        "the 7-DoF arm: five direct passes differ from one by {again:.3e}"
    );
}

#[test]
fn bounded_rows_beside_a_direct_block_converge_to_gauss_seidels_solution() {
    // Patch 11 groups only a joint's unbounded rows: a hinge between the pendulum and a free
    // body has its motor's row (force-limited, saturated here), five locked rows (one block)
    // and its limit's row (reached under gravity), in that order. Were the motor's row solved
    // in the block, unprojected, its impulse would pass its bound and the converged runs part.
    // The bounded rows still need Gauss–Seidel's passes, so one direct pass is not converged
    // here (unlike a weld alone).
    // Measured: 7.0e-14 between 500 passes of each; one direct pass 7.2e-2 away.
    let build = pendulum_hinged_to_a_free_body;
    let direct = joined_run(build, true, 500, 60);
    let converged = joined_run(build, false, 500, 60);
    let one_pass = joined_run(build, true, 1, 60);
    let (worst, unconverged) = (apart(&direct, &converged), apart(&one_pass, &converged));
    assert!(
        worst <= 1e-10,
        "direct and Gauss–Seidel at 500 passes differ by {worst:.3e}"
    );
    assert!(unconverged >= 1e-3, "one direct pass is already {unconverged:.3e} away");
    // The last step's motor and limit impulses about the hinge's axis (AngX): the motor at its
    // bound (0.002 N·m over the step), the limit pushing.
    let n = direct.len();
    let (motor, limit) = (direct[n - 12 + 3], direct[n - 6 + 3]);
    assert!(
        (motor + 0.002 / 60.0).abs() < 1e-15,
        "the motor is not saturated ({motor:e})"
    );
    assert!(limit.abs() > 1e-3, "the limit is not reached ({limit:e})");
}
