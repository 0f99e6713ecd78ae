//! Each Rust message struct agrees with its `.msg` text field by field: same names, same
//! order, same types (serde's view of the struct, traced, against the parsed definition).

use ::l04_msgs::l04_msgs as suite;
use ::l04_msgs::{RosMessage, builtin_interfaces, diagnostic_msgs, geometry_msgs, nav_msgs, rosgraph_msgs, sensor_msgs, std_msgs, std_srvs};
use serde_reflection::{ContainerFormat, Format, Tracer, TracerConfig};

/// One field of a `.msg`: name and type text (constants and comments skipped).
fn parse_fields(definition: &str) -> Vec<(String, String)> {
    definition
        .lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty())
        .filter_map(|l| {
            let mut parts = l.split_whitespace();
            let ty = parts.next()?.to_owned();
            let name = parts.next()?.to_owned();
            // `TYPE NAME=VALUE` is a constant, not a field.
            if name.contains('=') || parts.clone().next().is_some_and(|p| p.starts_with('=')) {
                return None;
            }
            Some((name, ty))
        })
        .collect()
}

/// The serde format a ROS field type must have.
fn expected_format(ty: &str) -> Format {
    if let Some(base) = ty.strip_suffix("[]") {
        return Format::Seq(Box::new(expected_format(base)));
    }
    if let Some(open) = ty.find('[') {
        let size: usize = ty[open + 1..ty.len() - 1].parse().expect("bounded arrays are not used");
        return Format::TupleArray { content: Box::new(expected_format(&ty[..open])), size };
    }
    match ty {
        "bool" => Format::Bool,
        "byte" | "uint8" | "char" => Format::U8,
        "int8" => Format::I8,
        "int16" => Format::I16,
        "uint16" => Format::U16,
        "int32" => Format::I32,
        "uint32" => Format::U32,
        "int64" => Format::I64,
        "uint64" => Format::U64,
        "float32" => Format::F32,
        "float64" => Format::F64,
        "string" => Format::Str,
        nested => Format::TypeName(nested.rsplit('/').next().unwrap().to_owned()),
    }
}

fn check<T: RosMessage>(rust_name: &str) {
    let mut tracer = Tracer::new(TracerConfig::default());
    tracer.trace_simple_type::<T>().unwrap_or_else(|e| panic!("{rust_name}: {e}"));
    let registry = tracer.registry().unwrap();
    let Some(ContainerFormat::Struct(fields)) = registry.get(rust_name) else { panic!("{rust_name} is not a struct in {registry:?}") };
    let mut expected = parse_fields(T::DEFINITION);
    if expected.is_empty() {
        // ROS 2 puts a one-byte placeholder into empty messages on the wire.
        expected.push(("structure_needs_at_least_one_member".into(), "uint8".into()));
    }
    let ours: Vec<(&str, &Format)> = fields.iter().map(|f| (f.name.as_str(), &f.value)).collect();
    assert_eq!(ours.len(), expected.len(), "{}: field count, Rust {ours:?} vs .msg {expected:?}", T::type_name());
    for ((name, format), (msg_name, msg_ty)) in ours.iter().zip(&expected) {
        assert_eq!(name, msg_name, "{}: field order/name", T::type_name());
        assert_eq!(**format, expected_format(msg_ty), "{}.{name}: type {msg_ty}", T::type_name());
    }
}

macro_rules! check_all {
    ($($ty:ty),* $(,)?) => {{
        let mut names = Vec::new();
        $(
            let rust_name = stringify!($ty).rsplit("::").next().unwrap().trim();
            check::<$ty>(rust_name);
            names.push((<$ty as RosMessage>::PACKAGE, <$ty as RosMessage>::NAME));
        )*
        names
    }};
}

#[test]
fn every_struct_matches_its_definition() {
    let checked = check_all!(
        builtin_interfaces::Time,
        std_msgs::Header,
        geometry_msgs::Vector3,
        geometry_msgs::Point,
        geometry_msgs::Quaternion,
        geometry_msgs::Pose,
        geometry_msgs::PoseWithCovariance,
        geometry_msgs::Twist,
        geometry_msgs::TwistWithCovariance,
        sensor_msgs::Imu,
        sensor_msgs::JointState,
        nav_msgs::Odometry,
        rosgraph_msgs::Clock,
        diagnostic_msgs::KeyValue,
        diagnostic_msgs::DiagnosticStatus,
        diagnostic_msgs::DiagnosticArray,
        std_srvs::TriggerRequest,
        std_srvs::TriggerResponse,
        suite::MotorState,
        suite::MotorCommand,
        suite::JointTargets,
        suite::GaitState,
        suite::PolicyAction,
        suite::JointEfforts,
        suite::ControlMode,
        geometry_msgs::PoseArray,
    );
    // Every .msg of the interface package has a Rust type and is built by its CMakeLists.
    let pkg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("l04_msgs");
    let cmake = std::fs::read_to_string(pkg.join("CMakeLists.txt")).unwrap();
    for entry in std::fs::read_dir(pkg.join("msg")).unwrap() {
        let file = entry.unwrap().file_name().into_string().unwrap();
        let name = file.strip_suffix(".msg").expect("only .msg files in msg/");
        assert!(checked.contains(&("l04_msgs", name)), "msg/{file} has no Rust struct");
        assert!(cmake.contains(&format!("\"msg/{file}\"")), "msg/{file} is not in CMakeLists.txt");
    }
}

#[test]
fn the_parser_sees_constants_defaults_and_arrays() {
    let fields = parse_fields(diagnostic_msgs::DiagnosticStatus::DEFINITION);
    assert_eq!(fields[0], ("level".into(), "byte".into()), "constants OK=0 … are skipped");
    let q = parse_fields(geometry_msgs::Quaternion::DEFINITION);
    assert_eq!(q[3], ("w".into(), "float64".into()), "default values are ignored");
    assert_eq!(expected_format("float64[9]"), Format::TupleArray { content: Box::new(Format::F64), size: 9 });
    assert_eq!(std_srvs::TriggerRequest::DEFINITION.trim(), "");
    assert_eq!(parse_fields(std_srvs::TriggerResponse::DEFINITION).len(), 2);
}

#[test]
fn time_conversion_round_trips_and_is_safe() {
    let t = builtin_interfaces::Time::from_secs_f64(12.345_678_9);
    assert_eq!((t.sec, t.nanosec), (12, 345_678_900));
    assert!((t.as_secs_f64() - 12.345_678_9).abs() < 1e-9);
    assert_eq!(builtin_interfaces::Time::from_secs_f64(f64::NAN), builtin_interfaces::Time::default());
    assert_eq!(builtin_interfaces::Time::from_secs_f64(-1.0), builtin_interfaces::Time::default());
}

#[test]
fn time_from_nanoseconds_is_exact_at_epoch_scale_and_saturates() {
    let t = builtin_interfaces::Time::from_nanos(1_765_674_123_123_456_789);
    assert_eq!((t.sec, t.nanosec), (1_765_674_123, 123_456_789));
    assert_eq!(builtin_interfaces::Time::from_nanos(u64::MAX).sec, i32::MAX);
}

#[test]
fn type_names_are_what_ros_2_prints() {
    assert_eq!(sensor_msgs::JointState::type_name(), "sensor_msgs/msg/JointState");
    assert_eq!(suite::PolicyAction::type_name(), "l04_msgs/msg/PolicyAction");
    assert_eq!(std_srvs::TriggerResponse::type_name(), "std_srvs/srv/Trigger_Response");
}
