//! bimanual's own logged messages (`bimanual.WrenchStamped`, `bimanual.TrackingError`,
//! `bimanual.InternalForce`), as protobuf like the Foxglove ones, so one reader decodes every
//! topic and Foxglove plots every field.
//!
//! Their schema is written out here (not derived) so that it can evolve: a field keeps its number
//! for good; a new field takes the next number. Vectors are `foxglove.Vector3` and times
//! `google.protobuf.Timestamp`, as in Foxglove's own schemas, so the field paths are the ones the
//! JSON logs had (`/wrench/left.force.x`).

use foxglove::messages::{Timestamp, Vector3};
use foxglove::{Encode, Schema};
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// Wrist force/torque: the wrench the arm exerts on the hand at the sensor origin (N, N·m), in
/// the sensor frame `frame_id` and in the torso frame `torso_frame_id`.
#[derive(Clone, PartialEq, Message)]
pub struct WrenchStamped {
    /// Log time of the reading ([`crate::log::LOG_EPOCH_NS`] + simulation time).
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    /// Name of the frame whose axes `force` and `torque` are in (the writer sets
    /// `<arm>_ft_sensor`).
    #[prost(string, tag = "2")]
    pub frame_id: String,
    /// Force (N), sensor axes.
    #[prost(message, optional, tag = "3")]
    pub force: Option<Vector3>,
    /// Torque (N·m) about the sensor origin, sensor axes.
    #[prost(message, optional, tag = "4")]
    pub torque: Option<Vector3>,
    /// Name of the torso (root) frame whose axes `force_in_torso` and `torque_in_torso` are in.
    #[prost(string, tag = "5")]
    pub torso_frame_id: String,
    /// The same force (N) in torso axes.
    #[prost(message, optional, tag = "6")]
    pub force_in_torso: Option<Vector3>,
    /// The same torque (N·m) about the sensor origin, in torso axes.
    #[prost(message, optional, tag = "7")]
    pub torque_in_torso: Option<Vector3>,
}

/// Payload error desired − actual: position per torso axis (mm), x-y-z and z-y-x Euler angle
/// differences (deg), and the norms.
#[derive(Clone, PartialEq, Message)]
pub struct TrackingError {
    /// Log time of the sample ([`crate::log::LOG_EPOCH_NS`] + simulation time).
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    /// Position error desired − actual per torso axis (mm).
    #[prost(message, optional, tag = "2")]
    pub position_mm: Option<Vector3>,
    /// Difference desired − actual of the x-y-z Euler angles (deg, each wrapped into [−180, 180)).
    #[prost(message, optional, tag = "3")]
    pub euler_xyz_deg: Option<Vector3>,
    /// Difference desired − actual of the z-y-x Euler angles (deg, each wrapped into [−180, 180)),
    /// in the sequence's order: `x` is the yaw (about z), `y` the pitch, `z` the roll (about x).
    #[prost(message, optional, tag = "4")]
    pub euler_zyx_deg: Option<Vector3>,
    /// Norm of the position error (mm).
    #[prost(double, tag = "5")]
    pub position_norm_mm: f64,
    /// Rotation angle between the desired and the actual attitude (deg).
    #[prost(double, tag = "6")]
    pub attitude_deg: f64,
}

/// Internal wrench of the hands on the payload: squeeze along the grasp line (N, positive
/// pressing together) and the norms of the internal force (N) and moment (N·m).
#[derive(Clone, PartialEq, Message)]
pub struct InternalForce {
    /// Log time of the sample ([`crate::log::LOG_EPOCH_NS`] + simulation time).
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    /// Squeeze along the line between the grasp points (N, positive pressing together).
    #[prost(double, tag = "2")]
    pub squeeze_n: f64,
    /// Norm of the internal force of the left-side hand's share (N).
    #[prost(double, tag = "3")]
    pub internal_force_n: f64,
    /// Norm of the internal moment of the left-side hand's share, about its grasp point (N·m).
    #[prost(double, tag = "4")]
    pub internal_moment_nm: f64,
}

const PACKAGE: &str = "bimanual";
const TIMESTAMP: &str = ".google.protobuf.Timestamp";
const VECTOR3: &str = ".foxglove.Vector3";

enum Field {
    Double,
    Text,
    Msg(&'static str),
}

fn message(name: &str, fields: &[(&str, Field)]) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field: fields
            .iter()
            .enumerate()
            .map(|(i, (field, kind))| {
                let (ty, type_name) = match kind {
                    Field::Double => (Type::Double, None),
                    Field::Text => (Type::String, None),
                    Field::Msg(t) => (Type::Message, Some(t.to_string())),
                };
                FieldDescriptorProto {
                    name: Some(field.to_string()),
                    json_name: Some(field.to_string()),
                    number: Some(i as i32 + 1),
                    label: Some(Label::Optional as i32),
                    r#type: Some(ty as i32),
                    type_name,
                    ..Default::default()
                }
            })
            .collect(),
        ..Default::default()
    }
}

/// The files a schema's FileDescriptorSet needs besides bimanual's own: Foxglove's Vector3 and
/// Google's Timestamp, taken from the SDK's own descriptors.
fn dependencies() -> Vec<FileDescriptorProto> {
    let set = |s: Option<Schema>| {
        let data = s.expect("Foxglove messages have schemas").data;
        FileDescriptorSet::decode(data.as_ref()).expect("the SDK's descriptors decode")
    };
    let mut files = set(Vector3::get_schema()).file;
    for f in set(foxglove::messages::PoseInFrame::get_schema()).file {
        if f.name() == "google/protobuf/timestamp.proto" {
            files.push(f);
        }
    }
    files
}

/// The schema of one of bimanual's messages: a FileDescriptorSet holding `bimanual/<name>.proto`
/// and its dependencies, as Foxglove and `mcap-protobuf-support` read protobuf schemas.
fn schema(name: &str, fields: &[(&str, Field)]) -> Schema {
    let mut file = dependencies();
    file.push(FileDescriptorProto {
        name: Some(format!("{PACKAGE}/{name}.proto")),
        package: Some(PACKAGE.into()),
        dependency: vec![
            "foxglove/Vector3.proto".into(),
            "google/protobuf/timestamp.proto".into(),
        ],
        message_type: vec![message(name, fields)],
        syntax: Some("proto3".into()),
        ..Default::default()
    });
    Schema::new(
        format!("{PACKAGE}.{name}"),
        "protobuf",
        FileDescriptorSet { file }.encode_to_vec(),
    )
}

macro_rules! encode_with_schema {
    ($t:ty, $schema:expr) => {
        impl Encode for $t {
            type Error = prost::EncodeError;
            fn get_schema() -> Option<Schema> {
                Some($schema)
            }
            fn get_message_encoding() -> String {
                "protobuf".to_string()
            }
            fn encode(&self, buf: &mut impl foxglove::bytes::BufMut) -> Result<(), prost::EncodeError> {
                Message::encode(self, buf)
            }
            fn encoded_len(&self) -> Option<usize> {
                Some(Message::encoded_len(self))
            }
        }
    };
}

encode_with_schema!(
    WrenchStamped,
    schema(
        "WrenchStamped",
        &[
            ("timestamp", Field::Msg(TIMESTAMP)),
            ("frame_id", Field::Text),
            ("force", Field::Msg(VECTOR3)),
            ("torque", Field::Msg(VECTOR3)),
            ("torso_frame_id", Field::Text),
            ("force_in_torso", Field::Msg(VECTOR3)),
            ("torque_in_torso", Field::Msg(VECTOR3)),
        ],
    )
);

encode_with_schema!(
    TrackingError,
    schema(
        "TrackingError",
        &[
            ("timestamp", Field::Msg(TIMESTAMP)),
            ("position_mm", Field::Msg(VECTOR3)),
            ("euler_xyz_deg", Field::Msg(VECTOR3)),
            ("euler_zyx_deg", Field::Msg(VECTOR3)),
            ("position_norm_mm", Field::Double),
            ("attitude_deg", Field::Double),
        ],
    )
);

encode_with_schema!(
    InternalForce,
    schema(
        "InternalForce",
        &[
            ("timestamp", Field::Msg(TIMESTAMP)),
            ("squeeze_n", Field::Double),
            ("internal_force_n", Field::Double),
            ("internal_moment_nm", Field::Double),
        ],
    )
);

#[cfg(test)]
mod tests {
    use super::*;

    /// The hand-written descriptor must describe what prost writes: same names, numbers, types.
    fn fields_of(schema: Schema) -> Vec<(String, i32, i32)> {
        let set = FileDescriptorSet::decode(schema.data.as_ref()).unwrap();
        let file = set.file.iter().find(|f| f.package() == PACKAGE).unwrap();
        let names: Vec<_> = set.file.iter().map(|f| f.name().to_string()).collect();
        for dep in &file.dependency {
            assert!(names.contains(dep), "{dep} missing from {names:?}");
        }
        file.message_type[0]
            .field
            .iter()
            .map(|f| (f.name().to_string(), f.number(), f.r#type() as i32))
            .collect()
    }

    #[test]
    fn schemas_name_every_field_with_its_number_and_type() {
        let s = WrenchStamped::get_schema().unwrap();
        assert_eq!(
            (s.name.as_str(), s.encoding.as_str()),
            ("bimanual.WrenchStamped", "protobuf")
        );
        let f = fields_of(s);
        assert_eq!(f[2], ("force".into(), 3, Type::Message as i32));
        assert_eq!(f[6], ("torque_in_torso".into(), 7, Type::Message as i32));
        let f = fields_of(TrackingError::get_schema().unwrap());
        assert_eq!(f[5], ("attitude_deg".into(), 6, Type::Double as i32));
        let f = fields_of(InternalForce::get_schema().unwrap());
        assert_eq!(
            f.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(),
            ["timestamp", "squeeze_n", "internal_force_n", "internal_moment_nm"]
        );
    }

    #[test]
    fn every_value_round_trips_bit_for_bit() {
        let v = |x: f64| {
            Some(Vector3 {
                x,
                y: -x / 3.0,
                z: 1e-300,
            })
        };
        let w = WrenchStamped {
            timestamp: Some(Timestamp::new(1_767_225_600, 123_456_789)),
            frame_id: "left_ft_sensor".into(),
            force: v(0.1),
            torque: v(-2.5e7),
            torso_frame_id: "torso".into(),
            force_in_torso: v(std::f64::consts::PI),
            torque_in_torso: v(0.0),
        };
        assert_eq!(WrenchStamped::decode(w.encode_to_vec().as_slice()).unwrap(), w);
        let e = TrackingError {
            timestamp: Some(Timestamp::new(5, 6)),
            position_mm: v(1e-9),
            euler_xyz_deg: v(2.0),
            euler_zyx_deg: v(3.0),
            position_norm_mm: 0.1 + 0.2,
            attitude_deg: 7.0,
        };
        assert_eq!(TrackingError::decode(e.encode_to_vec().as_slice()).unwrap(), e);
    }
}
