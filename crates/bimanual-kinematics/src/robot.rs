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
}

impl Robot {
    /// Builds a robot from arms already made; they must share one base frame name.
    pub fn new(name: impl Into<String>, arms: Vec<(String, Chain)>) -> Result<Robot, ModelError> {
        let Some((_, first)) = arms.first() else {
            return Err(ModelError::invalid("robot", "has no arms"));
        };
        let root = first.base_frame().to_string();
        for (arm_name, c) in &arms {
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
        })
    }

    /// Builds the arms `(name, base_link, tip_link)` from URDF text.
    pub fn from_urdf_str(text: &str, arms: &[(&str, &str, &str)]) -> Result<Robot, ModelError> {
        let model = urdf::parse(text)?;
        let chains = arms
            .iter()
            .map(|(name, base, tip)| Ok((name.to_string(), urdf::chain_from_urdf(&model, base, tip)?)))
            .collect::<Result<Vec<_>, ModelError>>()?;
        let mut robot = Robot::new(model.name.clone(), chains)?;
        robot.urdf = Some(text.to_string());
        Ok(robot)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The frame every arm's poses and Jacobians are expressed in.
    pub fn root_link(&self) -> &str {
        &self.root_link
    }

    pub fn arm(&self, name: &str) -> Option<&Chain> {
        self.arms.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    pub fn arms(&self) -> &[(String, Chain)] {
        &self.arms
    }

    pub fn arm_names(&self) -> impl Iterator<Item = &str> {
        self.arms.iter().map(|(n, _)| n.as_str())
    }

    pub fn urdf(&self) -> Option<&str> {
        self.urdf.as_deref()
    }
}
