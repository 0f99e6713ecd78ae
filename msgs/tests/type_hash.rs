//! RIHS01 type hashes against hashes computed by other implementations.
//!
//! The vectors: every one was computed with the `rosbags` Python package (0.11.9,
//! `Typestore.hash_rihs01`), from an empty type store holding exactly this crate's `.msg` texts;
//! rosbags' own bundled Jazzy and Kilted definitions give the same hashes for every standard
//! type here, so the crate's texts hash as upstream's do. Independently of rosbags:
//! - `sensor_msgs/msg/JointState`: `ros2 topic info --verbose` on a ROS 2 machine;
//! - `builtin_interfaces/msg/Time`, `geometry_msgs/msg/Point`, `geometry_msgs/msg/Vector3`,
//!   `service_msgs/msg/ServiceEventInfo`: the `*_EXPECTED_HASH` bytes in rosidl-generated
//!   `*__description.c` files;
//! - `sensor_msgs/msg/Imu` and the four `std_srvs/srv/Trigger*` hashes: published tables of
//!   other ROS 2 client implementations.
//!
//! rosbags maps `.msg` `char` to CHAR (13), rosidl to UINT8 (3): the ServiceEventInfo,
//! Trigger_Event and Trigger vectors are rosbags' with `char[16] client_gid` read as
//! `uint8[16]`, which gives rosidl's generated ServiceEventInfo hash.

use ::l04_msgs::l04_msgs as suite;
use ::l04_msgs::type_description::{Registry, TypeHashError, field_type};
use ::l04_msgs::{
    MESSAGE_DEFINITIONS, RosMessage, SERVICE_DEFINITIONS, builtin_interfaces, diagnostic_msgs, geometry_msgs, nav_msgs, rosgraph_msgs, sensor_msgs, std_msgs,
    std_srvs,
};

const KNOWN: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197"),
    ("diagnostic_msgs/msg/DiagnosticArray", "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"),
    ("diagnostic_msgs/msg/DiagnosticStatus", "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4"),
    ("diagnostic_msgs/msg/KeyValue", "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42"),
    ("geometry_msgs/msg/Point", "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"),
    ("geometry_msgs/msg/Pose", "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa"),
    ("geometry_msgs/msg/PoseArray", "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0"),
    ("geometry_msgs/msg/PoseWithCovariance", "RIHS01_9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb"),
    ("geometry_msgs/msg/Quaternion", "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684"),
    ("geometry_msgs/msg/Twist", "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"),
    ("geometry_msgs/msg/TwistWithCovariance", "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18"),
    ("geometry_msgs/msg/Vector3", "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d"),
    ("l04_msgs/msg/ControlMode", "RIHS01_6cf24adc5511c386c0b6b36e41515c91ef48cc68b29aeb68cbe9f48319a99e17"),
    ("l04_msgs/msg/GaitState", "RIHS01_f33e0cf36fb02e845c1e7bf8b0dc0aad79b4a2ca5ada0d07fa2a9d5b4c783ac4"),
    ("l04_msgs/msg/JointEfforts", "RIHS01_bf460687f89fdc2769180a6b1a9c58c4e5e3a86826b3e10249fcf83a1ab83696"),
    ("l04_msgs/msg/JointTargets", "RIHS01_6527db454ffd41cfb134aa7cb737f6c3e542e7605467db99bd24518d249e023d"),
    ("l04_msgs/msg/MotorCommand", "RIHS01_edfc5d2f2c1420aa0b3bf2a8ea6194ad893358c2349c1511df4f0eb2dde7bf01"),
    ("l04_msgs/msg/MotorState", "RIHS01_919c4659bc08ebc77c4fab827ba47b25a52c9a2440e6818d49f7782922e96425"),
    ("l04_msgs/msg/PolicyAction", "RIHS01_ca5c6352ed62c3c489ad8943d04492891b45cc266951f70a2d584e2efd79fe42"),
    ("nav_msgs/msg/Odometry", "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"),
    ("rosgraph_msgs/msg/Clock", "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564"),
    ("sensor_msgs/msg/Imu", "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"),
    ("sensor_msgs/msg/JointState", "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"),
    ("service_msgs/msg/ServiceEventInfo", "RIHS01_41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45"),
    ("std_msgs/msg/Header", "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"),
    ("std_srvs/srv/Trigger", "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"),
    ("std_srvs/srv/Trigger_Event", "RIHS01_ec4a1d26b0575e61906890342aba9523a2360e9845857c5590fa6e23bc39e1c2"),
    ("std_srvs/srv/Trigger_Request", "RIHS01_d010825374ce8918e72bfd826c82603e60f45419e932ea976f807b74a863a199"),
    ("std_srvs/srv/Trigger_Response", "RIHS01_2d946c21e2fc3f1e9ca6986a8191d85fcc70097a8bb7771a053564bc47009cdf"),
];

fn known(type_name: &str) -> &'static str {
    KNOWN.iter().find(|(n, _)| *n == type_name).unwrap_or_else(|| panic!("no vector for {type_name}")).1
}

#[test]
fn every_registered_type_hashes_as_ros_does() {
    let registry = Registry::builtin();
    let names: Vec<&str> = KNOWN.iter().map(|(n, _)| *n).collect();
    assert_eq!(registry.type_names(), names, "a vector for every type the crate can hash, and no more");
    for (name, hash) in KNOWN {
        assert_eq!(registry.type_hash(name).as_deref(), Ok(*hash), "{name}");
    }
}

fn check<T: RosMessage>() {
    let name = T::type_name();
    assert_eq!(T::type_hash().as_deref(), Ok(known(&name)), "{name} from its DEFINITION");
}

#[test]
fn every_rust_type_hashes_from_its_own_definition() {
    check::<builtin_interfaces::Time>();
    check::<std_msgs::Header>();
    check::<geometry_msgs::Vector3>();
    check::<geometry_msgs::Point>();
    check::<geometry_msgs::Quaternion>();
    check::<geometry_msgs::Pose>();
    check::<geometry_msgs::PoseArray>();
    check::<geometry_msgs::PoseWithCovariance>();
    check::<geometry_msgs::Twist>();
    check::<geometry_msgs::TwistWithCovariance>();
    check::<sensor_msgs::Imu>();
    check::<sensor_msgs::JointState>();
    check::<nav_msgs::Odometry>();
    check::<rosgraph_msgs::Clock>();
    check::<diagnostic_msgs::KeyValue>();
    check::<diagnostic_msgs::DiagnosticStatus>();
    check::<diagnostic_msgs::DiagnosticArray>();
    check::<std_srvs::TriggerRequest>();
    check::<std_srvs::TriggerResponse>();
    check::<suite::MotorState>();
    check::<suite::MotorCommand>();
    check::<suite::JointTargets>();
    check::<suite::GaitState>();
    check::<suite::PolicyAction>();
    check::<suite::JointEfforts>();
    check::<suite::ControlMode>();
}

#[test]
fn the_hashed_text_is_rosidls_json() {
    // json.dumps of rosbags' description of Header, byte for byte.
    let expected = concat!(
        r#"{"type_description": {"type_name": "std_msgs/msg/Header", "fields": ["#,
        r#"{"name": "stamp", "type": {"type_id": 1, "capacity": 0, "string_capacity": 0, "nested_type_name": "builtin_interfaces/msg/Time"}}, "#,
        r#"{"name": "frame_id", "type": {"type_id": 17, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}, "#,
        r#""referenced_type_descriptions": [{"type_name": "builtin_interfaces/msg/Time", "fields": ["#,
        r#"{"name": "sec", "type": {"type_id": 6, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}, "#,
        r#"{"name": "nanosec", "type": {"type_id": 7, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}]}"#,
    );
    let description = std_msgs::Header::type_description().unwrap();
    assert_eq!(description.hash_json(), expected);
    let bytes = description.hash_bytes();
    assert_eq!(bytes[..4], [0xf4, 0x9f, 0xb3, 0xae]);
    assert_eq!(description.type_hash(), known("std_msgs/msg/Header"));
}

#[test]
fn references_are_transitive_sorted_and_unique() {
    let d = nav_msgs::Odometry::type_description().unwrap();
    let names: Vec<&str> = d.referenced_type_descriptions.iter().map(|t| t.type_name.as_str()).collect();
    assert_eq!(
        names,
        [
            "builtin_interfaces/msg/Time",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/PoseWithCovariance",
            "geometry_msgs/msg/Quaternion",
            "geometry_msgs/msg/Twist",
            "geometry_msgs/msg/TwistWithCovariance",
            "geometry_msgs/msg/Vector3",
            "std_msgs/msg/Header",
        ]
    );
}

#[test]
fn constants_comments_and_defaults_do_not_change_the_hash() {
    let registry = Registry::builtin();
    let bare = "std_msgs/Header header\nuint64 tick\nuint8 mode\nstring reason\n";
    let hash = |text: &str| registry.describe_text("l04_msgs/msg/ControlMode", text).unwrap().type_hash();
    assert_eq!(hash(bare), known("l04_msgs/msg/ControlMode"));
    assert_eq!(hash(suite::ControlMode::DEFINITION), hash(bare));
    let decorated = "uint8 X=1\n  # note\nstd_msgs/Header   header # c\nuint64 tick 7\nuint8 mode\nstring reason \"why\"\n";
    assert_eq!(hash(decorated), hash(bare));
    // Field order is part of the type.
    assert_ne!(hash("std_msgs/Header header\nuint8 mode\nuint64 tick\nstring reason\n"), hash(bare));
}

/// Every field form of the grammar (but `char`, `wstring`); hashes from rosbags as above.
const EVERYTHING: &str = r#"# every field form the .msg grammar has (char and wstring aside)
int32 LIMIT=5
string GREETING = "hi # there"
bool flag true
byte raw
int8 i8 -1
uint8 u8
int16 i16
uint16 u16
int32 i32
uint32 u32
int64 i64
uint64 u64
float32 f32 1.5
float64 f64
string s "hello"
string<=8 short_s
int32[3] arr [1, 2, 3]
int32[<=4] bounded
int32[] unbounded
string<=5[2] short_strings
string[<=3] few_strings
geometry_msgs/Point[2] points
Empty[<=2] empties
Empty[] more_empties
"#;

#[test]
fn every_field_form_hashes_as_rosbags_does() {
    let mut registry = Registry::builtin();
    registry.insert_msg("l04_test/msg/Everything", EVERYTHING).unwrap();
    registry.insert_msg("l04_test/msg/Empty", "# nothing but a comment\n").unwrap();
    assert_eq!(registry.type_hash("l04_test/msg/Everything").unwrap(), "RIHS01_c078116a5dcecaa38e81737c1dca7ff4215daf8904cd9579d4c660e1976dc0dc");
    assert_eq!(registry.type_hash("l04_test/msg/Empty").unwrap(), "RIHS01_32bec32eec86d8da675c46f533b3690f5f4640957f73ac9b289f798a4687f04f");
    let d = registry.describe("l04_test/msg/Everything").unwrap();
    let field = |name: &str| {
        let f = d.type_description.fields.iter().find(|f| f.name == name).unwrap();
        let t = &f.field_type;
        (t.type_id, t.capacity, t.string_capacity, t.nested_type_name.as_str())
    };
    assert_eq!(d.type_description.fields.len(), 22, "constants are not fields");
    assert_eq!(field("raw"), (field_type::BYTE, 0, 0, ""));
    assert_eq!(field("short_s"), (field_type::BOUNDED_STRING, 0, 8, ""));
    assert_eq!(field("arr"), (field_type::INT32 + 48, 3, 0, ""));
    assert_eq!(field("bounded"), (field_type::INT32 + 96, 4, 0, ""));
    assert_eq!(field("unbounded"), (field_type::INT32 + 144, 0, 0, ""));
    assert_eq!(field("short_strings"), (field_type::BOUNDED_STRING + 48, 2, 5, ""));
    assert_eq!(field("points"), (field_type::NESTED_TYPE + 48, 2, 0, "geometry_msgs/msg/Point"));
    assert_eq!(field("empties"), (field_type::NESTED_TYPE + 96, 2, 0, "l04_test/msg/Empty"));
    let empty = &d.referenced_type_descriptions[1];
    assert_eq!(empty.type_name, "l04_test/msg/Empty");
    assert_eq!(empty.fields[0].name, "structure_needs_at_least_one_member");
    assert_eq!(empty.fields[0].field_type.type_id, field_type::UINT8);
}

#[test]
fn char_is_uint8_and_wstrings_have_their_ids() {
    let registry = Registry::builtin();
    let d = registry.describe_text("l04_test/msg/Chars", "char c\nchar[16] gid\nwstring w\nwstring<=3[<=2] ws\n").unwrap();
    let ids: Vec<(u8, u64, u64)> =
        d.type_description.fields.iter().map(|f| (f.field_type.type_id, f.field_type.capacity, f.field_type.string_capacity)).collect();
    assert_eq!(ids, [(3, 0, 0), (3 + 48, 16, 0), (18, 0, 0), (22 + 96, 2, 3)]);
}

#[test]
fn service_types_are_named_and_built_as_rosidl_does() {
    let registry = Registry::builtin();
    let request = registry.describe("std_srvs/srv/Trigger_Request").unwrap();
    assert_eq!(request.type_description.fields[0].name, "structure_needs_at_least_one_member");
    let service = registry.describe("std_srvs/srv/Trigger").unwrap();
    let fields: Vec<(&str, u8, &str)> =
        service.type_description.fields.iter().map(|f| (f.name.as_str(), f.field_type.type_id, f.field_type.nested_type_name.as_str())).collect();
    assert_eq!(
        fields,
        [
            ("request_message", 1, "std_srvs/srv/Trigger_Request"),
            ("response_message", 1, "std_srvs/srv/Trigger_Response"),
            ("event_message", 1, "std_srvs/srv/Trigger_Event"),
        ]
    );
    let event = registry.describe("std_srvs/srv/Trigger_Event").unwrap();
    let request_field = &event.type_description.fields[1].field_type;
    assert_eq!((request_field.type_id, request_field.capacity), (97, 1), "request: Trigger_Request[<=1]");
    // A .srv's relative references resolve to messages of its package.
    let mut registry = Registry::builtin();
    registry.insert_srv("geometry_msgs/srv/Probe", "Point at\n---\nVector3 v\n").unwrap();
    let response = registry.describe("geometry_msgs/srv/Probe_Response").unwrap();
    assert_eq!(response.type_description.fields[0].field_type.nested_type_name, "geometry_msgs/msg/Vector3");
}

#[test]
fn bad_definitions_are_errors_naming_type_and_line() {
    let registry = Registry::builtin();
    let err = registry.describe_text("l04_test/msg/Bad", "uint8 ok\n\nfloat65 x\n").unwrap_err();
    assert!(matches!(&err, TypeHashError::Parse { type_name, line: 3, text, .. } if type_name == "l04_test/msg/Bad" && text == "float65 x"), "{err:?}");
    assert_eq!(err.to_string(), "l04_test/msg/Bad, line 3: unknown type (neither a primitive nor `Name` / `package/Name`): `float65 x`");
    for text in ["int32[0] a\n", "int32[x] a\n", "int32[3 a\n", "uint8\n", "uint8 Bad\n", "uint8 a\nuint8 a\n", "uint8[2] A=1\n", "uint8<=3 a\n"] {
        assert!(matches!(registry.describe_text("l04_test/msg/Bad", text), Err(TypeHashError::Parse { line: 1 | 2, .. })), "{text:?}");
    }

    let err = registry.describe_text("l04_test/msg/Bad", "std_msgs/Header h\nMissing m\n").unwrap_err();
    assert_eq!(err, TypeHashError::UnknownType { type_name: "l04_test/msg/Bad".into(), field: "m".into(), nested: "l04_test/msg/Missing".into() });

    // A nested definition that does not parse is reported as itself.
    let mut broken = Registry::builtin();
    broken.insert_msg("l04_test/msg/Inner", "uint8 a\nuint8 b c d\nbogus% x\n").unwrap();
    let err = broken.describe_text("l04_test/msg/Outer", "Inner i\n").unwrap_err();
    assert!(matches!(&err, TypeHashError::Parse { type_name, line: 3, .. } if type_name == "l04_test/msg/Inner"), "{err:?}");

    let mut looped = Registry::builtin();
    looped.insert_msg("l04_test/msg/A", "B[] b\n").unwrap();
    looped.insert_msg("l04_test/msg/B", "A[] a\n").unwrap();
    assert!(matches!(looped.describe("l04_test/msg/A"), Err(TypeHashError::Recursive { .. })));

    let mut srv = Registry::empty();
    srv.insert_srv("l04_test/srv/Twice", "---\n---\n").unwrap();
    let err = srv.describe("l04_test/srv/Twice_Request").unwrap_err();
    assert_eq!(err, TypeHashError::ServiceSeparator { type_name: "l04_test/srv/Twice".into(), found: 2 });
    srv.insert_srv("l04_test/srv/Lines", "uint8 a\n---\nuint8 b\nuint8 bad-name\n").unwrap();
    assert!(matches!(srv.describe("l04_test/srv/Lines_Response"), Err(TypeHashError::Parse { line: 4, .. })));

    for name in ["std_msgs/Header", "std_msgs/action/X", "Std/msg/X", "std_msgs/msg/header", "a/msg/B/C"] {
        assert!(matches!(registry.type_hash(name), Err(TypeHashError::BadTypeName { .. })), "{name}");
    }
    assert_eq!(registry.type_hash("std_msgs/msg/String"), Err(TypeHashError::NotFound("std_msgs/msg/String".into())));
    assert!(Registry::empty().insert_srv("std_srvs/srv/Trigger_Request", "").is_err());
    assert!(Registry::empty().insert_msg("std_srvs/srv/Trigger", "").is_err());
}

#[test]
fn the_definition_tables_hold_every_file_in_msgs() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut on_disk = Vec::new();
    let mut dirs = vec![root.join("l04_msgs/msg")];
    for pkg in std::fs::read_dir(root.join("definitions")).unwrap() {
        let pkg = pkg.unwrap().path();
        dirs.push(pkg.join("msg"));
        dirs.push(pkg.join("srv"));
    }
    for dir in dirs.iter().filter(|d| d.is_dir()) {
        let pkg = if dir.starts_with(root.join("l04_msgs")) {
            "l04_msgs".to_owned()
        } else {
            dir.parent().unwrap().file_name().unwrap().to_str().unwrap().to_owned()
        };
        for file in std::fs::read_dir(dir).unwrap() {
            let path = file.unwrap().path();
            let kind = path.extension().unwrap().to_str().unwrap().to_owned();
            let name = path.file_stem().unwrap().to_str().unwrap().to_owned();
            on_disk.push((kind, pkg.clone(), name, std::fs::read_to_string(&path).unwrap()));
        }
    }
    on_disk.sort();
    let mut tables: Vec<(String, String, String, String)> = MESSAGE_DEFINITIONS
        .iter()
        .map(|(p, n, t)| ("msg".to_owned(), p.to_string(), n.to_string(), t.to_string()))
        .chain(SERVICE_DEFINITIONS.iter().map(|(p, n, t)| ("srv".to_owned(), p.to_string(), n.to_string(), t.to_string())))
        .collect();
    tables.sort();
    assert_eq!(tables, on_disk);
}
