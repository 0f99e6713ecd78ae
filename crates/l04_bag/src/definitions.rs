//! Message definitions for the MCAP schemas and RIHS01 hashes for `topic_type_hash`.
//!
//! A schema's data is the `ros2msg` "full text" rosbag2 assembles
//! (`rosbag2_cpp::LocalMessageDefinitionSource::get_full_text`): the type's `.msg` text, then
//! for every dependency not yet written, depth first, a newline, a line of 80 `=`, a line
//! `MSG: pkg/Name` and that dependency's own full text. A type's dependencies are the
//! non-primitive field types of its text, taken in sorted order (rosbag2 keeps them in a
//! `std::set`), a bare `Name` meaning the type's own package.

use std::borrow::Cow;
use std::collections::{BTreeSet, HashSet};

use l04_msgs::type_description::Registry;

use crate::error::DefinitionError;

/// Schema encoding of `.msg` full texts.
pub const ROS2MSG: &str = "ros2msg";

/// rosbag2's delimiter line between definitions (80 `=`).
pub const DELIMITER: &str = "================================================================================";

/// rosbag2's `ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH`.
const MAX_DEPTH: usize = 50;

/// The field types rosbag2's dependency scan treats as primitive.
const PRIMITIVES: [&str; 14] =
    ["bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "string"];

/// A schema as stored in the MCAP file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MessageDefinition {
    /// `ros2msg` for the texts this crate writes.
    pub encoding: String,
    pub text: String,
}

/// Every message type a bag can be written with: its `.msg` text and its RIHS01 hash.
///
/// [`TypeCatalog::builtin`] holds every type of `l04_msgs` (standard and suite types); add
/// others with [`TypeCatalog::insert_msg`].
#[derive(Clone, Debug)]
pub struct TypeCatalog {
    /// The texts and their hashes: `l04_msgs`' registry, the one store of definitions.
    registry: Registry,
}

impl Default for TypeCatalog {
    fn default() -> Self {
        Self::builtin()
    }
}

impl TypeCatalog {
    /// Every message of `l04_msgs::MESSAGE_DEFINITIONS`.
    pub fn builtin() -> Self {
        Self { registry: Registry::builtin() }
    }

    /// Adds or replaces a message type (`pkg/msg/Name`) given its `.msg` text.
    pub fn insert_msg(&mut self, type_name: &str, text: impl Into<Cow<'static, str>>) -> Result<(), DefinitionError> {
        split_type_name(type_name)?;
        self.registry.insert_msg(type_name, text)?;
        Ok(())
    }

    /// The `.msg` text of a known type.
    pub fn text(&self, type_name: &str) -> Option<&str> {
        self.registry.msg_text(type_name)
    }

    /// The RIHS01 hash (`RIHS01_<hex>`) of a known type, as rosbag2 writes `topic_type_hash`.
    pub fn type_hash(&self, type_name: &str) -> Result<String, DefinitionError> {
        split_type_name(type_name)?;
        Ok(self.registry.type_hash(type_name)?)
    }

    /// The schema rosbag2 writes for `type_name` (see the module documentation).
    pub fn definition(&self, type_name: &str) -> Result<MessageDefinition, DefinitionError> {
        split_type_name(type_name)?;
        let mut seen = HashSet::new();
        let text = self.full_text(type_name, type_name, &mut seen, MAX_DEPTH)?;
        Ok(MessageDefinition { encoding: ROS2MSG.to_owned(), text })
    }

    fn full_text(&self, type_name: &str, root: &str, seen: &mut HashSet<String>, depth: usize) -> Result<String, DefinitionError> {
        if depth == 0 {
            return Err(DefinitionError::TooDeep(root.to_owned()));
        }
        let text =
            self.registry.msg_text(type_name).ok_or_else(|| DefinitionError::NotFound { type_name: type_name.to_owned(), needed_by: root.to_owned() })?;
        let (package, _) = split_type_name(type_name)?;
        let mut out = text.to_string();
        for dep in dependencies(text, package) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(DELIMITER);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                let full = match dep.split_once('/') {
                    Some((pkg, name)) if !name.contains('/') => format!("{pkg}/msg/{name}"),
                    _ => dep.clone(),
                };
                out.push_str(&self.full_text(&full, root, seen, depth - 1)?);
            }
        }
        Ok(out)
    }
}

/// `pkg/msg/Name` → (`pkg`, `Name`).
fn split_type_name(type_name: &str) -> Result<(&str, &str), DefinitionError> {
    let mut parts = type_name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some("msg"), Some(name), None) if !pkg.is_empty() && !name.is_empty() => Ok((pkg, name)),
        _ => Err(DefinitionError::BadTypeName(type_name.to_owned())),
    }
}

/// The dependencies of a `.msg` text as rosbag2 finds them: on every line, the leading type
/// token (`[A-Za-z0-9_/]+`, an optional `[...]`, then whitespace) unless it is a primitive;
/// comment lines and bounded strings (`string<=N`) have no such token.
fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    let mut deps = BTreeSet::new();
    for line in text.lines() {
        let line = line.trim_start();
        let end = line.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/')).unwrap_or(line.len());
        let (ty, mut rest) = line.split_at(end);
        if ty.is_empty() {
            continue;
        }
        if let Some(array) = rest.strip_prefix('[') {
            match array.find(']') {
                Some(close) => rest = &array[close + 1..],
                None => continue,
            }
        }
        if !rest.starts_with(char::is_whitespace) || PRIMITIVES.contains(&ty) {
            continue;
        }
        deps.insert(if ty.contains('/') { ty.to_owned() } else { format!("{package}/{ty}") });
    }
    deps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_are_sorted_and_package_relative() {
        let text = "# comment Foo bar\nstd_msgs/Header header\nfloat64[6] x\nMotorState[] motors  # bare name\nstring<=8 s\nuint8 MODE=1\ngeometry_msgs/Vector3[<=3] v\n";
        let deps: Vec<String> = dependencies(text, "l04_msgs").into_iter().collect();
        assert_eq!(deps, ["geometry_msgs/Vector3", "l04_msgs/MotorState", "std_msgs/Header"]);
    }

    #[test]
    fn imu_full_text_lists_each_dependency_once() {
        let catalog = TypeCatalog::builtin();
        let def = catalog.definition("sensor_msgs/msg/Imu").unwrap();
        let headers: Vec<&str> = def.text.lines().filter(|l| l.starts_with("MSG: ")).collect();
        // Sorted at each level, depth first: Quaternion, Vector3, Header, then Header's Time.
        assert_eq!(headers, ["MSG: geometry_msgs/Quaternion", "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]);
        assert!(def.text.starts_with(catalog.text("sensor_msgs/msg/Imu").unwrap()));
        assert!(matches!(catalog.definition("sensor_msgs/Imu"), Err(DefinitionError::BadTypeName(_))));
        assert!(matches!(catalog.definition("foo_msgs/msg/Bar"), Err(DefinitionError::NotFound { .. })));
    }
}
