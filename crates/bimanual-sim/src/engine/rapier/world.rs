//! Building the world: both arms as multibodies on the fixed torso at the initial posture, the
//! payload a link of the first arm welded to the second hand; stepping it and reading the joints
//! back.

use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::dynamics::DynamicsWork;
use bimanual_kinematics::se3::Pose;
use bimanual_kinematics::wrench::GraspGeometry;
use nalgebra::{DVector, Matrix3, Vector3, Vector6};
use rapier3d_f64::prelude as rp;

use super::settings::{PhysicsSettings, integration, joint_gains};
use super::{Arm, CARRIER, RapierEngine, rv, to_rapier, x_onto_z};
use crate::engine::Sensing;
use crate::error::SimError;
use crate::setup::Setup;

impl RapierEngine {
    /// Builds the world at the setup's initial posture, the payload at its start pose and the
    /// loop closed exactly.
    pub fn new(setup: &Setup, urdf: &urdf_rs::Robot, settings: PhysicsSettings) -> Result<RapierEngine, SimError> {
        let (params, steps_per_control) = integration(&settings, setup.control_period_s)?;
        let mut bodies = rp::RigidBodySet::new();
        let colliders = rp::ColliderSet::new();
        let mut multibody_joints = rp::MultibodyJointSet::new();
        let mut impulse_joints = rp::ImpulseJointSet::new();

        let shared_root = bodies.insert(rp::RigidBodyBuilder::fixed().pose(rp::Pose::IDENTITY).build());
        let mut built = Vec::with_capacity(2);
        for i in 0..2 {
            let chain = setup.chains[i].clone();
            let name = &setup.arm_names[i];
            let n = chain.dof();
            let q0 = &setup.q0[i];
            let mut frames = vec![Pose::identity(); n];
            chain.frames_into(q0, &mut frames).map_err(SimError::from)?;
            let root = if settings.single_multibody || i == 0 {
                shared_root
            } else {
                bodies.insert(rp::RigidBodyBuilder::fixed().pose(rp::Pose::IDENTITY).build())
            };
            let mut parent = root;
            let mut handles = Vec::with_capacity(n);
            let mut parents = Vec::with_capacity(n);
            let mut first_joint = None;
            let mut axis_in_parent = Vec::with_capacity(n);
            for (j, frame) in frames.iter().enumerate() {
                let inertial = chain.inertials()[j];
                let mp = mass_properties(&inertial.com_m, inertial.mass_kg, &inertial.inertia_kg_m2);
                let body = bodies.insert(
                    rp::RigidBodyBuilder::dynamic()
                        .pose(to_rapier(frame))
                        .additional_mass_properties(mp)
                        .can_sleep(false)
                        .build(),
                );
                let frame1 = chain.parent_link_from_axis(j) * x_onto_z();
                let frame2 = chain.axis_from_link(j).inverse() * x_onto_z();
                axis_in_parent.push(chain.parent_link_from_axis(j).rotation * Vector3::z());
                let joint = rp::GenericJointBuilder::new(rp::JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(to_rapier(&frame1))
                    .local_frame2(to_rapier(&frame2))
                    .build();
                let h = multibody_joints
                    .insert(parent, body, joint, true)
                    .ok_or_else(|| SimError::Setup(format!("rapier refused joint {} of arm {name:?}", j + 1)))?;
                first_joint.get_or_insert(h);
                handles.push(body);
                parents.push(parent);
                parent = body;
            }
            let (sensor_frame, last_link_from_sensor, hand) = sensor_and_hand(
                urdf,
                &chain,
                name,
                settings.sensor_frames[i].as_deref(),
                &setup.scenario.name,
            )?;
            let effort = chain
                .joints()
                .iter()
                .map(|j| j.effort_limit_nm * settings.effort_scale)
                .collect();
            let dofs = [setup.chains[0].dof(), setup.chains[1].dof()];
            let (stiffness, damping) = joint_gains(&settings, &chain, name, i, dofs)?;
            built.push(Arm {
                name: name.clone(),
                last_link_from_tool: chain.last_link_from_tool(),
                last_link_from_sensor,
                sensor_frame,
                bodies: handles,
                parents,
                first_joint: first_joint.ok_or_else(|| SimError::Setup(format!("arm {name:?} has no joints")))?,
                link_ids: vec![0; n],
                dofs: vec![0; n],
                weld: None,
                weld_impulse: [Vector3::zeros(); 2],
                hand,
                effort,
                stiffness,
                damping,
                axis_in_parent,
                state: JointState::at_rest(q0),
                previous_target: q0.clone(),
                hand_velocity: None,
                work: DynamicsWork::new(n),
                explicit: vec![0.0; n],
                stiff: vec![0.0; n],
                chain,
            });
        }
        let mut arms: [Arm; 2] = match built.try_into() {
            Ok(a) => a,
            Err(_) => return Err(SimError::Setup("two arms expected".into())),
        };

        // The payload is a link of the first arm's multibody, fixed to its hand, and the second
        // hand closes the loop with one weld: the grasp is one set of six rows, solved against
        // the reduced-coordinate dynamics, instead of two welds that hold the loop shut only
        // as far as the iterations converge (0.3-0.45 N of spurious squeeze at 8 iterations).
        let payload_props = setup.scenario.payload;
        let mp = mass_properties(&Vector3::zeros(), payload_props.mass_kg, &payload_props.inertia_kg_m2);
        let payload = bodies.insert(
            rp::RigidBodyBuilder::dynamic()
                .pose(to_rapier(&setup.payload_start))
                .additional_mass_properties(mp)
                .can_sleep(false)
                .build(),
        );
        let (carrier, closer) = (CARRIER, 1 - CARRIER);
        // A misplaced grasp moves where the welds hold the payload, not the controller's model.
        let held = [0, 1].map(|i| {
            let o = setup.scenario.grasp_offset_m[i];
            Pose::translation(o.x, o.y, o.z) * setup.grasp.payload_from_hand[i]
        });
        let grip = rp::FixedJointBuilder::new()
            .local_frame1(to_rapier(&arms[carrier].last_link_from_tool))
            .local_frame2(to_rapier(&held[carrier]));
        multibody_joints
            .insert(arms[carrier].last_body(), payload, grip, true)
            .ok_or_else(|| SimError::Setup("rapier refused the payload as a link of the first arm".into()))?;
        let weld = rp::FixedJointBuilder::new()
            .local_frame1(to_rapier(&arms[closer].last_link_from_tool))
            .local_frame2(to_rapier(&held[closer]))
            .contacts_enabled(false);
        arms[closer].weld = Some(impulse_joints.insert(arms[closer].last_body(), payload, weld, true));

        let mut engine = RapierEngine {
            params,
            gravity: rv(&settings.gravity),
            settings,
            pipeline: rp::PhysicsPipeline::new(),
            islands: rp::IslandManager::new(),
            broad_phase: rp::BroadPhaseBvh::new(),
            narrow_phase: rp::NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            soft_bodies: rp::SoftBodySet::new(),
            ccd: rp::CCDSolver::new(),
            arms,
            payload,
            payload_props,
            payload_external: Vector6::zeros(),
            payload_start_momentum: None,
            grasp: held,
            model_grasp: setup.grasp.payload_from_hand,
            geometry: GraspGeometry::new(&setup.grasp.payload_from_hand),
            steps_per_control,
            sensing: Sensing {
                joint_torque_nm: setup.q0.each_ref().map(|q| DVector::zeros(q.len())),
                joint_feedforward_nm: setup.q0.each_ref().map(|q| DVector::zeros(q.len())),
                ..Sensing::default()
            },
        };
        engine.set_initial_posture(setup)?;
        engine.read_sensing(None, [0, 0]);
        engine.settle(setup)?;
        Ok(engine)
    }

    /// Puts the multibody joints at q0 (Rapier has no setter: apply the displacement), removes
    /// Rapier's default joint damping and installs the PD springs at rest.
    fn set_initial_posture(&mut self, setup: &Setup) -> Result<(), SimError> {
        let missing = || SimError::Setup("a multibody link went missing while building the world".into());
        for i in 0..2 {
            let q0 = &setup.q0[i];
            let arm = &mut self.arms[i];
            for j in 0..arm.dof() {
                arm.link_ids[j] = self
                    .multibody_joints
                    .rigid_body_link(arm.bodies[j])
                    .map(|l| l.id)
                    .ok_or_else(missing)?;
            }
            let (mb, _) = self.multibody_joints.get_mut(arm.first_joint).ok_or_else(missing)?;
            // Until forward kinematics runs, a new multibody counts a free root's 6 DoF.
            mb.forward_kinematics(&self.bodies, true);
            for (j, &q) in q0.iter().enumerate() {
                let link = mb.link_mut(arm.link_ids[j]).ok_or_else(missing)?;
                let current = link.joint.coords()[3];
                link.joint.apply_displacement(&[q - current]);
                link.joint.set_spring(3, arm.stiffness[j], q);
                arm.dofs[j] = link.assembly_id();
            }
            // Replaces Rapier's default damping of 0.1 on every joint.
            for (&dof, &d) in arm.dofs.iter().zip(&arm.damping) {
                mb.damping_mut()[dof] = d;
            }
            mb.forward_kinematics(&self.bodies, true);
            mb.update_rigid_bodies(&mut self.bodies, true);
        }
        for arm in self.arms.iter_mut() {
            read_joints(&self.multibody_joints, arm);
        }
        Ok(())
    }

    pub(super) fn step_once(&mut self) {
        self.pipeline.step(
            self.gravity,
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

/// A body's mass properties for Rapier: centre of mass (m), mass (kg), inertia about the centre
/// of mass (kg·m²). Rapier keeps inverse principal moments, a zero one meaning a rotation
/// locked (infinitely stiff), and inverts them back for a multibody link: one zero moment of an
/// otherwise positive inertia (a thin rod about its axis, valid in a URDF) made the arm's mass
/// matrix blow up (10¹² rad/s within the settling). Such moments are raised to
/// [`MIN_PRINCIPAL_MOMENT`] of the largest; a point mass (all moments zero) and every other
/// inertia go to Rapier unchanged.
pub(super) fn mass_properties(com_m: &Vector3<f64>, mass_kg: f64, inertia_kg_m2: &Matrix3<f64>) -> rp::MassProperties {
    let eigen = inertia_kg_m2.symmetric_eigen();
    let largest = eigen.eigenvalues.max();
    let floor = MIN_PRINCIPAL_MOMENT * largest;
    let inertia = if largest > 0.0 && eigen.eigenvalues.iter().any(|&m| m < floor) {
        let raised = eigen.eigenvalues.map(|m| m.max(floor));
        eigen.eigenvectors * Matrix3::from_diagonal(&raised) * eigen.eigenvectors.transpose()
    } else {
        *inertia_kg_m2
    };
    rp::MassProperties::with_inertia_matrix(rv(com_m), mass_kg, inertia.into())
}

/// The smallest principal moment Rapier is given, as a fraction of the body's largest: a rod's
/// moment about its own axis becomes 1e-9 of its moment across it (for a 1 kg, 0.5 m rod about
/// 2e-11 kg·m², against 1e-4 kg·m² of a typical joint's rotor inertia).
pub(super) const MIN_PRINCIPAL_MOMENT: f64 = 1e-9;

/// Reads the arm's joint angles and rates from its multibody into `arm.state` (NaN if the
/// multibody is gone).
pub(super) fn read_joints(set: &rp::MultibodyJointSet, arm: &mut Arm) {
    let st = &mut arm.state;
    let Some((mb, _)) = set.get(arm.first_joint) else {
        st.q.fill(f64::NAN);
        return;
    };
    for (j, &id) in arm.link_ids.iter().enumerate() {
        if let Some(link) = mb.link(id) {
            st.q[j] = link.joint().coords()[3];
            st.qd[j] = mb.joint_velocity(link)[0];
        }
    }
}

/// The wrist sensor's frame name, its pose on the last link and the hand's mass properties
/// beyond it (sensor frame). The sensor is the frame named `sensor_frame` if given, else `<arm>_ft_sensor` if the
/// chain has it, else the tip link itself; the hand is everything rigidly attached beyond it.
/// `scenario` names the scenario whose file gave `sensor_frame`.
fn sensor_and_hand(
    urdf: &urdf_rs::Robot,
    chain: &bimanual_kinematics::Chain,
    arm: &str,
    sensor_frame: Option<&str>,
    scenario: &str,
) -> Result<(String, Pose, bimanual_kinematics::chain::Inertial), SimError> {
    let conventional = format!("{arm}_ft_sensor");
    let name = match sensor_frame {
        Some(n) => n.to_string(),
        None if chain.fixed_frame(&conventional).is_some() => conventional,
        // The tip link, also where a tool offset (`tip_from_tool`) moved the tool beyond it.
        None => chain.tip_frame().to_string(),
    };
    let last = chain.dof();
    let link_from_sensor = if name == chain.tool_frame() {
        chain.last_link_from_tool()
    } else {
        let frame = chain.fixed_frame(&name).ok_or_else(|| {
            let known: Vec<&str> = chain
                .fixed_frames()
                .iter()
                .filter(|f| f.link == last)
                .map(|f| f.name.as_str())
                .collect();
            SimError::Setup(format!(
                "sensor frame {name:?} of arm {arm:?} is not a link fixed to the arm's last moving link; \
                 frames there: {}",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            ))
        })?;
        if frame.link != last {
            return Err(SimError::Setup(format!(
                "sensor frame {name:?} of arm {arm:?} must be fixed to the arm's last moving link (link {last}), \
                 it is on link {}",
                frame.link
            )));
        }
        // The sensor model takes the payload's wrench on the hand as passing through the
        // sensor: the tool must hang below it (a sibling frame would read the payload wrongly).
        if !bimanual_kinematics::urdf::is_fixed_below(urdf, &name, chain.tip_frame()) {
            let problem = format!(
                "{name:?} is not on the way from arm {arm:?}'s last moving link to its tool {:?}, so the \
                 payload's load would not pass through a sensor there; name a frame on that path",
                chain.tool_frame()
            );
            return Err(match sensor_frame {
                Some(_) => SimError::scenario(scenario, &format!("robot.arms.{arm}.sensor_frame"), problem),
                None => SimError::Setup(format!("the conventional wrist sensor frame {problem}")),
            });
        }
        frame.link_from_frame
    };
    let hand = bimanual_kinematics::urdf::fixed_subtree_inertial(urdf, &name).map_err(SimError::from)?;
    Ok((name, link_from_sensor, hand))
}
