//! Building the world: both arms as multibodies on the fixed torso at the initial posture, the
//! payload welded to both hands; stepping it and reading the joints back.

use bimanual_kinematics::coordination::JointState;
use bimanual_kinematics::dynamics::DynamicsWork;
use bimanual_kinematics::se3::Pose;
use bimanual_kinematics::wrench::GraspGeometry;
use nalgebra::{SVector, Vector3};
use rapier3d_f64::prelude as rp;

use super::settings::{PhysicsSettings, integration};
use super::{Arm, RapierEngine, rv, to_rapier, x_onto_z};
use crate::engine::{DOF, Sensing};
use crate::error::SimError;
use crate::setup::Setup;

impl RapierEngine {
    /// Builds the world at the setup's initial posture, the payload at its start pose and the
    /// welds closed exactly.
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
            let q0 = setup.q0[i];
            let mut frames = vec![Pose::identity(); DOF];
            chain.frames_into(q0.as_slice(), &mut frames).map_err(SimError::from)?;
            let root = if settings.single_multibody || i == 0 {
                shared_root
            } else {
                bodies.insert(rp::RigidBodyBuilder::fixed().pose(rp::Pose::IDENTITY).build())
            };
            let mut parent = root;
            let mut handles = [shared_root; DOF];
            let mut parents = [shared_root; DOF];
            let mut first_joint = None;
            let mut axis_in_parent = [Vector3::z(); DOF];
            for j in 0..DOF {
                let inertial = chain.inertials()[j];
                let mp = rp::MassProperties::with_inertia_matrix(
                    rv(&inertial.com_m),
                    inertial.mass_kg,
                    inertial.inertia_kg_m2.into(),
                );
                let body = bodies.insert(
                    rp::RigidBodyBuilder::dynamic()
                        .pose(to_rapier(&frames[j]))
                        .additional_mass_properties(mp)
                        .can_sleep(false)
                        .build(),
                );
                let frame1 = chain.parent_link_from_axis(j) * x_onto_z();
                let frame2 = chain.axis_from_link(j).inverse() * x_onto_z();
                axis_in_parent[j] = chain.parent_link_from_axis(j).rotation * Vector3::z();
                let joint = rp::GenericJointBuilder::new(rp::JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(to_rapier(&frame1))
                    .local_frame2(to_rapier(&frame2))
                    .build();
                let h = multibody_joints.insert(parent, body, joint, true).ok_or_else(|| {
                    SimError::Setup(format!(
                        "rapier refused joint {} of the {} arm",
                        j + 1,
                        setup.arm_names[i]
                    ))
                })?;
                first_joint.get_or_insert(h);
                handles[j] = body;
                parents[j] = parent;
                parent = body;
            }
            let sensor_name = format!("{}_ft_sensor", setup.arm_names[i]);
            let sensor = chain.fixed_frame(&sensor_name).ok_or_else(|| {
                SimError::Setup(format!("the {} arm has no frame {sensor_name:?}", setup.arm_names[i]))
            })?;
            if sensor.link != DOF {
                return Err(SimError::Setup(format!("{sensor_name:?} must be fixed to link 7")));
            }
            let hand = bimanual_kinematics::urdf::fixed_subtree_inertial(urdf, &sensor_name).map_err(SimError::from)?;
            let effort = std::array::from_fn(|j| chain.joints()[j].effort_limit_nm * settings.effort_scale);
            built.push(Arm {
                link7_from_tool: chain.last_link_from_tool(),
                link7_from_sensor: sensor.link_from_frame,
                chain,
                bodies: handles,
                parents,
                first_joint: first_joint.expect("seven joints were inserted"),
                link_ids: [0; DOF],
                dofs: [0; DOF],
                weld: rp::ImpulseJointHandle::invalid(),
                hand,
                effort,
                axis_in_parent,
                state: JointState {
                    q: q0,
                    qd: SVector::zeros(),
                },
                previous_target: q0,
                hand_velocity: None,
                work: DynamicsWork::new(DOF),
            });
        }
        let mut arms: [Arm; 2] = match built.try_into() {
            Ok(a) => a,
            Err(_) => return Err(SimError::Setup("two arms expected".into())),
        };

        // Payload and welds, created at the actual hand poses so the loop closes exactly.
        let payload_props = setup.scenario.payload;
        let mp = rp::MassProperties::with_inertia_matrix(
            rp::Vector::ZERO,
            payload_props.mass_kg,
            payload_props.inertia_kg_m2.into(),
        );
        let payload = bodies.insert(
            rp::RigidBodyBuilder::dynamic()
                .pose(to_rapier(&setup.payload_start))
                .additional_mass_properties(mp)
                .can_sleep(false)
                .build(),
        );
        for (i, arm) in arms.iter_mut().enumerate() {
            let weld = rp::FixedJointBuilder::new()
                .local_frame1(to_rapier(&arm.link7_from_tool))
                .local_frame2(to_rapier(&setup.grasp.payload_from_hand[i]))
                .contacts_enabled(false);
            arm.weld = impulse_joints.insert(arm.bodies[DOF - 1], payload, weld, true);
        }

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
            grasp: setup.grasp.payload_from_hand,
            geometry: GraspGeometry::new(&setup.grasp.payload_from_hand),
            steps_per_control,
            sensing: Sensing::default(),
        };
        engine.set_initial_posture(setup)?;
        engine.sensing = engine.read_sensing(None, &[SVector::zeros(); 2], [0, 0]);
        engine.settle(setup)?;
        Ok(engine)
    }

    /// Puts the multibody joints at q0 (Rapier has no setter: apply the displacement), removes
    /// Rapier's default joint damping and installs the PD springs at rest.
    fn set_initial_posture(&mut self, setup: &Setup) -> Result<(), SimError> {
        let missing = || SimError::Setup("a multibody link went missing while building the world".into());
        for i in 0..2 {
            let q0 = setup.q0[i];
            let (stiffness, damping) = (
                self.settings.joint_stiffness_nm_per_rad,
                self.settings.joint_damping_nms_per_rad,
            );
            for j in 0..DOF {
                self.arms[i].link_ids[j] = self
                    .multibody_joints
                    .rigid_body_link(self.arms[i].bodies[j])
                    .map(|l| l.id)
                    .ok_or_else(missing)?;
            }
            let arm = &mut self.arms[i];
            let (mb, _) = self.multibody_joints.get_mut(arm.first_joint).ok_or_else(missing)?;
            // Until forward kinematics runs, a new multibody counts a free root's 6 DoF.
            mb.forward_kinematics(&self.bodies, true);
            for j in 0..DOF {
                let link = mb.link_mut(arm.link_ids[j]).ok_or_else(missing)?;
                let current = link.joint.coords()[3];
                link.joint.apply_displacement(&[q0[j] - current]);
                link.joint.set_spring(3, stiffness[j], q0[j]);
                arm.dofs[j] = link.assembly_id();
            }
            // Replaces Rapier's default damping of 0.1 on every joint.
            for (&dof, &d) in arm.dofs.iter().zip(&damping) {
                mb.damping_mut()[dof] = d;
            }
            mb.forward_kinematics(&self.bodies, true);
            mb.update_rigid_bodies(&mut self.bodies, true);
        }
        for arm in self.arms.iter_mut() {
            arm.state = read_joints(&self.multibody_joints, arm);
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

pub(super) fn read_joints(set: &rp::MultibodyJointSet, arm: &Arm) -> JointState<DOF> {
    let mut st = JointState::<DOF> {
        q: SVector::zeros(),
        qd: SVector::zeros(),
    };
    if let Some((mb, _)) = set.get(arm.first_joint) {
        for j in 0..DOF {
            if let Some(link) = mb.link(arm.link_ids[j]) {
                st.q[j] = link.joint().coords()[3];
                st.qd[j] = mb.joint_velocity(link)[0];
            }
        }
    } else {
        st.q.fill(f64::NAN);
    }
    st
}
