//! Checks that the Rust structs, their declared `FIELDS` and the `.msg`
//! files agree field for field.

use super::*;
use crate::ros::msg_spec::parse_fields;
use serde::ser::{self, Impossible, Serialize, SerializeStruct};

/// Records the (name, type) of every field serde visits, flattening nothing:
/// nested structs are reported by their serde struct name.
#[derive(Default)]
struct Layout {
    fields: Vec<(String, String)>,
    current: Option<String>,
}

#[derive(Debug)]
struct Unsupported(String);
impl std::fmt::Display for Unsupported {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Unsupported {}
impl ser::Error for Unsupported {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Unsupported(msg.to_string())
    }
}

/// Serializer for one field value: reports its type name.
struct TypeOf;

macro_rules! prim {
    ($($f:ident: $t:ty => $n:expr),*) => {$(
        fn $f(self, _v: $t) -> Result<String, Unsupported> { Ok($n.to_string()) }
    )*};
}
macro_rules! unsupported {
    ($($f:ident: $t:ty),*) => {$(
        fn $f(self, _v: $t) -> Result<String, Unsupported> { Err(Unsupported(stringify!($f).into())) }
    )*};
}

impl ser::Serializer for TypeOf {
    type Ok = String;
    type Error = Unsupported;
    type SerializeSeq = Impossible<String, Unsupported>;
    type SerializeTuple = Impossible<String, Unsupported>;
    type SerializeTupleStruct = Impossible<String, Unsupported>;
    type SerializeTupleVariant = Impossible<String, Unsupported>;
    type SerializeMap = Impossible<String, Unsupported>;
    type SerializeStruct = NestedName;
    type SerializeStructVariant = Impossible<String, Unsupported>;
    prim!(serialize_str: &str => "string", serialize_f64: f64 => "float64", serialize_i32: i32 => "int32",
          serialize_u32: u32 => "uint32", serialize_u64: u64 => "uint64");
    unsupported!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i64: i64,
                 serialize_u8: u8, serialize_u16: u16, serialize_f32: f32, serialize_char: char,
                 serialize_bytes: &[u8], serialize_unit_struct: &'static str);
    fn serialize_none(self) -> Result<String, Unsupported> {
        Err(Unsupported("none".into()))
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<String, Unsupported> {
        Err(Unsupported("some".into()))
    }
    fn serialize_unit(self) -> Result<String, Unsupported> {
        Err(Unsupported("unit".into()))
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<String, Unsupported> {
        Err(Unsupported("variant".into()))
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: &T,
    ) -> Result<String, Unsupported> {
        Err(Unsupported("newtype".into()))
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<String, Unsupported> {
        Err(Unsupported("variant".into()))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Unsupported> {
        Err(Unsupported("seq".into()))
    }
    fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Unsupported> {
        Err(Unsupported("tuple".into()))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unsupported> {
        Err(Unsupported("map".into()))
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<NestedName, Unsupported> {
        Ok(NestedName(name.to_string()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Unsupported> {
        Err(Unsupported("variant".into()))
    }
}

/// A nested struct field: reported by its Rust struct name.
struct NestedName(String);
impl SerializeStruct for NestedName {
    type Ok = String;
    type Error = Unsupported;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        _: &'static str,
        _: &T,
    ) -> Result<(), Unsupported> {
        Ok(())
    }
    fn end(self) -> Result<String, Unsupported> {
        Ok(self.0)
    }
}

impl SerializeStruct for &mut Layout {
    type Ok = ();
    type Error = Unsupported;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        value: &T,
    ) -> Result<(), Unsupported> {
        let ty = value.serialize(TypeOf)?;
        self.fields.push((key.to_string(), ty));
        Ok(())
    }
    fn end(self) -> Result<(), Unsupported> {
        Ok(())
    }
}

/// Every `Serializer` method but `serialize_struct`, failing.
macro_rules! top_unsupported {
    () => {
        top_unsupported!(@prim serialize_bool: bool, serialize_i8: i8, serialize_i16: i16,
            serialize_i32: i32, serialize_i64: i64, serialize_u8: u8, serialize_u16: u16,
            serialize_u32: u32, serialize_u64: u64, serialize_f32: f32, serialize_f64: f64,
            serialize_char: char, serialize_str: &str, serialize_bytes: &[u8],
            serialize_unit_struct: &'static str);
        fn serialize_none(self) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_unit(self) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_newtype_struct<T: ?Sized + Serialize>(self, _: &'static str, _: &T) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_newtype_variant<T: ?Sized + Serialize>(self, _: &'static str, _: u32, _: &'static str, _: &T) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_tuple_variant(self, _: &'static str, _: u32, _: &'static str, _: usize) -> Result<Self::SerializeTupleVariant, Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Unsupported> { Err(Unsupported("top".into())) }
        fn serialize_struct_variant(self, _: &'static str, _: u32, _: &'static str, _: usize) -> Result<Self::SerializeStructVariant, Unsupported> { Err(Unsupported("top".into())) }
    };
    (@prim $($f:ident: $t:ty),*) => {$(
        fn $f(self, _: $t) -> Result<(), Unsupported> { Err(Unsupported("top".into())) }
    )*};
}

/// Top-level: only `serialize_struct` is meaningful.
struct Top<'a>(&'a mut Layout);
impl<'a> ser::Serializer for Top<'a> {
    type Ok = ();
    type Error = Unsupported;
    type SerializeSeq = Impossible<(), Unsupported>;
    type SerializeTuple = Impossible<(), Unsupported>;
    type SerializeTupleStruct = Impossible<(), Unsupported>;
    type SerializeTupleVariant = Impossible<(), Unsupported>;
    type SerializeMap = Impossible<(), Unsupported>;
    type SerializeStruct = &'a mut Layout;
    type SerializeStructVariant = Impossible<(), Unsupported>;
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<&'a mut Layout, Unsupported> {
        self.0.current = Some(name.to_string());
        Ok(self.0)
    }
    top_unsupported!();
}

/// Maps a Rust struct name of a nested field to its `.msg` spelling.
fn msg_spelling_of_rust(name: &str) -> String {
    match name {
        "Header" => "std_msgs/Header".into(),
        "Time" => "builtin_interfaces/Time".into(),
        other => other.into(),
    }
}

fn check<M: RosMessage + Default>() {
    // 1. The Rust struct as serde sees it.
    let mut layout = Layout::default();
    M::default().serialize(Top(&mut layout)).unwrap();
    let rust: Vec<(String, String)> = layout
        .fields
        .into_iter()
        .map(|(n, t)| (n, msg_spelling_of_rust(&t)))
        .collect();
    // 2. The declared FIELDS.
    let declared: Vec<(String, String)> = M::FIELDS
        .iter()
        .map(|(n, t)| (n.to_string(), t.msg_spelling().to_string()))
        .collect();
    // 3. The .msg definition.
    let msg: Vec<(String, String)> = parse_fields(M::DEFINITION)
        .unwrap()
        .into_iter()
        .map(|f| {
            assert!(!f.is_array, "{}: arrays are not mirrored", M::type_name());
            (f.name, f.type_name)
        })
        .collect();
    assert_eq!(
        rust,
        msg,
        "{}: Rust struct differs from .msg",
        M::type_name()
    );
    assert_eq!(declared, msg, "{}: FIELDS differ from .msg", M::type_name());
}

#[test]
fn rust_types_match_msg_files_field_for_field() {
    check::<Time>();
    check::<Header>();
    check::<VehicleState>();
    check::<AccelerationCommand>();
    check::<CoordinatorStatus>();
    check::<EpisodeEvent>();
    check::<RejectedInput>();
}

#[test]
fn msg_files_on_disk_are_the_embedded_ones() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("msgs/msg");
    for (file, text) in [
        ("VehicleState.msg", VehicleState::DEFINITION),
        ("AccelerationCommand.msg", AccelerationCommand::DEFINITION),
        ("CoordinatorStatus.msg", CoordinatorStatus::DEFINITION),
        ("EpisodeEvent.msg", EpisodeEvent::DEFINITION),
        ("RejectedInput.msg", RejectedInput::DEFINITION),
    ] {
        assert_eq!(std::fs::read_to_string(dir.join(file)).unwrap(), text);
    }
    // Exactly these five messages, all listed in CMakeLists.txt.
    let cmake = std::fs::read_to_string(dir.parent().unwrap().join("CMakeLists.txt")).unwrap();
    let mut on_disk: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    on_disk.sort();
    assert_eq!(
        on_disk,
        [
            "AccelerationCommand.msg",
            "CoordinatorStatus.msg",
            "EpisodeEvent.msg",
            "RejectedInput.msg",
            "VehicleState.msg"
        ]
    );
    for f in on_disk {
        assert!(
            cmake.contains(&format!("\"msg/{f}\"")),
            "{f} missing from CMakeLists.txt"
        );
    }
}

#[test]
fn type_names_follow_ros_conventions() {
    assert_eq!(VehicleState::type_name(), "crossway_msgs/msg/VehicleState");
    assert_eq!(
        VehicleState::dds_type_name(),
        "crossway_msgs::msg::dds_::VehicleState_"
    );
}

#[test]
fn time_conversions() {
    let t = Time::from_nanos(-1);
    assert_eq!(
        t,
        Time {
            sec: -1,
            nanosec: 999_999_999
        }
    );
    assert_eq!(t.as_nanos(), -1);
    assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
    assert_eq!(Time::from_nanos(1_500_000_000).as_secs_f64(), 1.5);
}

#[test]
fn statuses_written_before_the_appended_fields_still_decode() {
    use crate::ros::cdr::encode;
    // The first layout (before the output clamp), as a tuple: CDR lays both out alike.
    let head = (
        Header::intersection(Time { sec: 3, nanosec: 4 }),
        17u64,
        4u32,
        "vics".to_string(),
        "policy: cannot serve".to_string(),
        1e-3,
        2e-2,
        4e-3,
        1u32,
        9u32,
    );
    let v1 = CoordinatorStatus::decode_compatible(&encode(&head).unwrap()).unwrap();
    assert_eq!((v1.cycle, v1.vehicles, v1.rejected_inputs), (17, 4, 9));
    assert_eq!(v1.fallback_reason, "policy: cannot serve");
    assert_eq!((v1.clamped_commands, v1.supervised_vehicles), (0, 0));
    assert!(v1.supervisor_compute_s.is_nan() && v1.supervisor_replaced_ids.is_empty());
    // The layout with the clamp, before the supervisor.
    let v2 = CoordinatorStatus::decode_compatible(&encode(&(head.clone(), 2u32)).unwrap()).unwrap();
    assert_eq!((v2.clamped_commands, v2.supervisor_replaced), (2, 0));
    assert!(v2.supervisor_compute_s.is_nan());
    // The current layout as it is, and what is no status at all stays an error.
    let now = CoordinatorStatus {
        supervised_vehicles: 4,
        supervisor_replaced: 1,
        supervisor_compute_s: 3e-5,
        supervisor_replaced_ids: "a,b".into(),
        ..v2.clone()
    };
    let back = CoordinatorStatus::decode_compatible(&encode(&now).unwrap()).unwrap();
    assert_eq!(back.replaced_ids().collect::<Vec<_>>(), ["a", "b"]);
    assert_eq!(back.supervisor_compute_s, 3e-5);
    assert!(CoordinatorStatus::decode_compatible(&[0, 1, 0, 0, 1]).is_err());
    assert!(CoordinatorStatus::decode_compatible(&encode(&(1u8, 2u8)).unwrap()).is_err());
}
