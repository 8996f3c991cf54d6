//! A robot: named arms (serial chains) that share one root frame.

use crate::chain::Chain;
use crate::error::ModelError;
use crate::urdf;

/// Named arms sharing one base frame (the torso for the humanoid), plus the URDF text they came
/// from, if any.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    root_link: String,
    arms: Vec<(String, Chain)>,
    urdf: Option<String>,
    /// `urdf` parsed (and edited), shared by clones: the physics and the log's `/tf` tree
    /// build from it without parsing the text again.
    model: Option<std::sync::Arc<urdf_rs::Robot>>,
    notes: Vec<String>,
    /// Loaded with locked joints, limit overrides or tool offsets.
    has_options: bool,
}

impl Robot {
    /// Builds a robot from arms already made; they must share one base frame name.
    pub fn new(name: impl Into<String>, arms: Vec<(String, Chain)>) -> Result<Robot, ModelError> {
        let Some((_, first)) = arms.first() else {
            return Err(ModelError::invalid("robot", "has no arms"));
        };
        let root = first.base_frame().to_string();
        for (arm_name, c) in &arms {
            if arm_name.trim().is_empty() {
                return Err(ModelError::invalid("arm ''", "needs a name"));
            }
            if c.base_frame() != root {
                return Err(ModelError::invalid(
                    format!("arm '{arm_name}'"),
                    format!(
                        "starts at '{}' but the first arm starts at '{root}'; all arms need one base frame",
                        c.base_frame()
                    ),
                ));
            }
            if arms.iter().filter(|(n, _)| n == arm_name).count() > 1 {
                return Err(ModelError::invalid(format!("arm '{arm_name}'"), "name is used twice"));
            }
        }
        Ok(Robot {
            name: name.into(),
            root_link: root,
            arms,
            urdf: None,
            model: None,
            notes: Vec::new(),
            has_options: false,
        })
    }

    /// Builds the arms `(name, base_link, tip_link)` from URDF text.
    pub fn from_urdf_str(text: &str, arms: &[(&str, &str, &str)]) -> Result<Robot, ModelError> {
        let specs: Vec<ArmSpec> = arms
            .iter()
            .map(|(name, base, tip)| ArmSpec {
                name: name.to_string(),
                base_link: base.to_string(),
                tip_link: tip.to_string(),
                tip_from_tool: None,
            })
            .collect();
        Robot::from_urdf_with(text, &specs, &urdf::Overrides::default())
    }

    /// Builds the arms from URDF text with the model edited by `overrides` (locked joints,
    /// limits) first; the robot keeps the edited model (as URDF text) for physics and logs.
    ///
    /// Movable joints that move with an arm but are on no arm's chain (fingers, a gripper) are
    /// locked at 0 the same way, so their links count in the arm's mass properties instead of
    /// being dropped; [`Robot::notes`] says which.
    pub fn from_urdf_with(text: &str, arms: &[ArmSpec], overrides: &urdf::Overrides) -> Result<Robot, ModelError> {
        let mut model = urdf::parse(text)?;
        overrides.apply(&mut model)?;
        let mut notes = Vec::new();
        let ends: Vec<(&str, &str)> = arms
            .iter()
            .map(|a| (a.base_link.as_str(), a.tip_link.as_str()))
            .collect();
        let passengers = urdf::joints_carried_by_chains(&model, &ends)?;
        if !passengers.is_empty() {
            // A mimic joint is locked where its master is (a review: a finger mimicking one
            // locked at 0.03 m stayed at 0, its frames 3 cm off).
            let values: Vec<(String, (f64, f64))> = passengers
                .iter()
                .map(|j| (j.clone(), urdf::mimic_locked_value(&model, j, &overrides.locked)))
                .collect();
            // Those not at 0: mimics where their master is, and joints whose limits exclude the
            // value (the nearest limit is taken).
            let followers: Vec<String> = values
                .iter()
                .filter(|(_, (wanted, taken))| *wanted != 0.0 || *taken != 0.0)
                .map(|(j, (wanted, taken))| match wanted == taken {
                    true => format!("{j} at {taken}"),
                    false => format!("{j} at {taken}, its limit ({wanted} wanted)"),
                })
                .collect();
            let locked: Vec<(String, f64)> = values.into_iter().map(|(j, (_, taken))| (j, taken)).collect();
            let except = if followers.is_empty() {
                String::new()
            } else {
                format!(
                    " (except {}: mimics where their master is, or at a limit)",
                    followers.join(", ")
                )
            };
            notes.push(format!(
                "joints {} move with an arm but are on no arm's chain: locked at 0{except}, so their links count in \
                 the arm's mass properties (lock them at another angle with locked=)",
                passengers.join(", ")
            ));
            // A mimic of a joint that stays movable (an arm joint) cannot follow it once locked.
            for j in &passengers {
                if let Some((master, _, _)) = urdf::mimics(&model, j)
                    && !passengers.contains(&master)
                    && !overrides.locked.iter().any(|(l, _)| *l == master)
                {
                    notes.push(format!(
                        "joint {j} mimics {master}, which moves: locked, {j} cannot follow it (its links stay where \
                         {master} = 0 puts them)"
                    ));
                }
            }
            let lock = urdf::Overrides {
                locked,
                limits: Vec::new(),
            };
            lock.apply(&mut model)?;
        }
        let text = if overrides.is_empty() && notes.is_empty() {
            text.to_string()
        } else {
            urdf::to_text(&model)?
        };
        let chains = arms
            .iter()
            .map(|a| {
                let chain = urdf::chain_from_urdf(&model, &a.base_link, &a.tip_link)?;
                let Some(offset) = &a.tip_from_tool else {
                    return Ok((a.name.clone(), chain));
                };
                // The offset's tool frame is named after the arm; a URDF link of that name
                // (often the tip link itself) would make two frames answer to it.
                let tool = format!("{}_tool", a.name);
                if model.links.iter().any(|l| l.name == tool) {
                    return Err(ModelError::invalid(
                        format!("arm '{}'", a.name),
                        format!(
                            "tip_from_tool names the offset tool frame '{tool}', but the URDF already has a link \
                             '{tool}'; rename that link (or the arm)"
                        ),
                    ));
                }
                Ok((a.name.clone(), chain.with_tool_offset(offset, tool)))
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        if let Some((joint, ..)) = overrides
            .limits
            .iter()
            .find(|(j, ..)| !chains.iter().any(|(_, c)| c.joint_names().any(|n| n == j)))
        {
            return Err(ModelError::invalid(
                format!("joint '{joint}'"),
                "is given limits but is on no arm's chain; limits apply to arm joints",
            ));
        }
        if let Some(note) = arms.first().and_then(|a| tilted_base_note(&model, &a.base_link)) {
            notes.push(note);
        }
        let has_options = !overrides.is_empty() || arms.iter().any(|a| a.tip_from_tool.is_some());
        let mut robot = Robot::new(model.name.clone(), chains)?;
        robot.urdf = Some(text);
        robot.model = Some(std::sync::Arc::new(model));
        robot.has_options = has_options;
        robot.notes = notes;
        Ok(robot)
    }

    /// Whether the robot was loaded with locked joints, limit overrides or tool offsets (which a
    /// scenario file must then repeat in its `[robot]` table).
    pub fn has_options(&self) -> bool {
        self.has_options
    }

    /// What loading changed in the model, or found in it, that a user should know (joints
    /// locked because they ride on an arm without being on its chain; an arms' base turned from
    /// the URDF's root, which gravity's default does not follow).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }
}

/// One arm of a URDF robot: its chain and an optional tool offset beyond the tip link.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmSpec {
    /// Name of the arm in the robot, e.g. `left`.
    pub name: String,
    /// URDF link the chain starts at (the frame its poses and Jacobians are in).
    pub base_link: String,
    /// URDF link the chain ends at (the tool frame unless `tip_from_tool` is given).
    pub tip_link: String,
    /// `tip_from_tool`: the tool frame on the tip link (None: the tip link itself).
    pub tip_from_tool: Option<crate::se3::Pose>,
}

impl Robot {
    /// Name of the robot (the URDF `<robot name>` for a URDF robot).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The frame every arm's poses and Jacobians are expressed in.
    pub fn root_link(&self) -> &str {
        &self.root_link
    }

    /// The arm of that name, if any.
    pub fn arm(&self, name: &str) -> Option<&Chain> {
        self.arms.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    /// All arms with their names, in the order given.
    pub fn arms(&self) -> &[(String, Chain)] {
        &self.arms
    }

    /// Names of the arms, in order.
    pub fn arm_names(&self) -> impl Iterator<Item = &str> {
        self.arms.iter().map(|(n, _)| n.as_str())
    }

    /// The URDF text of the robot: the model as loaded, edited if overrides or locked joints
    /// changed it; `None` for a robot built with [`Robot::new`].
    pub fn urdf(&self) -> Option<&str> {
        self.urdf.as_deref()
    }

    /// The model [`Robot::urdf`] holds, parsed (the same links and joints as parsing that
    /// text); `None` for a robot built with [`Robot::new`].
    pub fn urdf_model(&self) -> Option<&std::sync::Arc<urdf_rs::Robot>> {
        self.model.as_ref()
    }
}

/// A note when the arms' base link is turned (through fixed joints) from the URDF's root: the
/// physics takes gravity along the base link's −z unless told otherwise, where a Pinocchio or
/// MuJoCo user expects the root's.
fn tilted_base_note(model: &urdf_rs::Robot, base: &str) -> Option<String> {
    let (root, root_from_base) = urdf::fixed_pose_in_root(model, base)?;
    let angle = root_from_base.rotation.angle();
    if root == base || angle < 1e-9 {
        return None;
    }
    let down = root_from_base.rotation.inverse() * nalgebra::Vector3::new(0.0, 0.0, -9.81);
    Some(format!(
        "the arms' base link '{base}' is turned {:.3}° from the URDF root '{root}': gravity (gravity_m_s2) is in \
         '{base}' axes, −9.81 m/s² along its z unless given; the root's −z there is gravity_m_s2 = [{:.6}, {:.6}, {:.6}]",
        angle.to_degrees(),
        down.x,
        down.y,
        down.z
    ))
}
