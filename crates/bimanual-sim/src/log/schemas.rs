//! JSON Schemas of the logged messages. The Foxglove ones describe the structures Foxglove
//! documents under these exact names (it recognises a schema by its name); they are written
//! here, not copied. Times are `{sec, nsec}`, quaternions `{x, y, z, w}`.

const TIME: &str = r#"{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]}"#;
const DURATION: &str = r#"{"type":"object","title":"duration","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"required":["sec","nsec"]}"#;
const VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]}"#;
const QUAT: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}"#;
const COLOR: &str = r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}},"required":["r","g","b","a"]}"#;

fn pose() -> String {
    format!(
        r#"{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}},"required":["position","orientation"]}}"#
    )
}

pub fn frame_transforms() -> String {
    format!(
        r#"{{"title":"foxglove.FrameTransforms","description":"A set of transforms between frames","type":"object","properties":{{"transforms":{{"type":"array","items":{{"type":"object","title":"foxglove.FrameTransform","properties":{{"timestamp":{TIME},"parent_frame_id":{{"type":"string"}},"child_frame_id":{{"type":"string"}},"translation":{VEC3},"rotation":{QUAT}}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]}}}}}},"required":["transforms"]}}"#
    )
}

pub fn joint_states() -> String {
    format!(
        r#"{{"title":"foxglove.JointStates","description":"Positions (rad), velocities (rad/s) and efforts (N·m) of joints","type":"object","properties":{{"timestamp":{TIME},"joints":{{"type":"array","items":{{"type":"object","title":"foxglove.JointState","properties":{{"name":{{"type":"string"}},"position":{{"type":"number"}},"velocity":{{"type":"number"}},"acceleration":{{"type":"number"}},"effort":{{"type":"number"}}}},"required":["name"]}}}}}},"required":["timestamp","joints"]}}"#
    )
}

pub fn pose_in_frame() -> String {
    format!(
        r#"{{"title":"foxglove.PoseInFrame","description":"A timestamped pose in a named frame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{}}},"required":["timestamp","frame_id","pose"]}}"#,
        pose()
    )
}

pub fn scene_update() -> String {
    let arrow = format!(
        r#"{{"type":"object","title":"foxglove.ArrowPrimitive","properties":{{"pose":{},"shaft_length":{{"type":"number"}},"shaft_diameter":{{"type":"number"}},"head_length":{{"type":"number"}},"head_diameter":{{"type":"number"}},"color":{COLOR}}},"required":["pose","shaft_length","shaft_diameter","head_length","head_diameter","color"]}}"#,
        pose()
    );
    let cube = format!(
        r#"{{"type":"object","title":"foxglove.CubePrimitive","properties":{{"pose":{},"size":{VEC3},"color":{COLOR}}},"required":["pose","size","color"]}}"#,
        pose()
    );
    let any = r#"{"type":"array","items":{"type":"object"}}"#;
    let kv = r#"{"type":"array","items":{"type":"object","properties":{"key":{"type":"string"},"value":{"type":"string"}},"required":["key","value"]}}"#;
    format!(
        r#"{{"title":"foxglove.SceneUpdate","description":"Entities to draw in the 3D panel","type":"object","properties":{{"deletions":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"type":{{"type":"integer"}},"id":{{"type":"string"}}}},"required":["timestamp","type","id"]}}}},"entities":{{"type":"array","items":{{"type":"object","title":"foxglove.SceneEntity","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{DURATION},"frame_locked":{{"type":"boolean"}},"metadata":{kv},"arrows":{{"type":"array","items":{arrow}}},"cubes":{{"type":"array","items":{cube}}},"spheres":{any},"cylinders":{any},"lines":{any},"triangles":{any},"texts":{any},"models":{any}}},"required":["timestamp","frame_id","id","lifetime","frame_locked","metadata","arrows","cubes","spheres","cylinders","lines","triangles","texts","models"]}}}}}},"required":["deletions","entities"]}}"#
    )
}

pub fn wrench() -> String {
    format!(
        r#"{{"title":"bimanual.WrenchStamped","description":"Wrist force/torque: the wrench the arm exerts on the hand at the sensor origin (N, N·m), in the sensor frame frame_id and in the torso frame","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"force":{VEC3},"torque":{VEC3},"torso_frame_id":{{"type":"string"}},"force_in_torso":{VEC3},"torque_in_torso":{VEC3}}},"required":["timestamp","frame_id","force","torque","torso_frame_id","force_in_torso","torque_in_torso"]}}"#
    )
}

pub fn tracking_error() -> String {
    format!(
        r#"{{"title":"bimanual.TrackingError","description":"Payload error desired - actual: position per torso axis (mm), x-y-z and z-y-x Euler angle differences (deg), norms","type":"object","properties":{{"timestamp":{TIME},"position_mm":{VEC3},"euler_xyz_deg":{VEC3},"euler_zyx_deg":{VEC3},"position_norm_mm":{{"type":"number"}},"attitude_deg":{{"type":"number"}}}},"required":["timestamp","position_mm","euler_xyz_deg","euler_zyx_deg","position_norm_mm","attitude_deg"]}}"#
    )
}

pub fn internal_force() -> String {
    format!(
        r#"{{"title":"bimanual.InternalForce","description":"Internal wrench of the hands on the payload: squeeze along the grasp line (N, positive pressing together) and the norms of the internal force (N) and moment (N·m)","type":"object","properties":{{"timestamp":{TIME},"squeeze_n":{{"type":"number"}},"internal_force_n":{{"type":"number"}},"internal_moment_nm":{{"type":"number"}}}},"required":["timestamp","squeeze_n","internal_force_n","internal_moment_nm"]}}"#
    )
}
