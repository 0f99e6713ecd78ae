//! RIHS01 type hashes (REP-2011), computed from `.msg` / `.srv` texts the way ROS 2 computes
//! them at build time (`rosidl_generator_type_description`, Iron and later).
//!
//! A definition is parsed into a `type_description_interfaces/msg/TypeDescription`: the type's
//! own fields plus every type it references, transitively, sorted by name. The hash is the
//! SHA-256 of that description as the compact JSON rosidl writes (Python's `json.dumps` with
//! `", "` / `": "` separators and default values left out), prefixed with `RIHS01_`.
//!
//! What takes part: field names and types, in order. What does not: comments, constants and
//! default values (rosidl drops the defaults before hashing), so none of them changes a hash.
//!
//! `.msg` → IDL as `rosidl_adapter` maps it: `byte` is `octet` (BYTE), `char` is `uint8`
//! (UINT8, so `service_msgs/msg/ServiceEventInfo`'s `char[16]` hashes as ROS's does), `float32`
//! / `float64` are FLOAT / DOUBLE. An empty structure gets the member
//! `uint8 structure_needs_at_least_one_member`, as rosidl_parser adds it.
//!
//! Services: `pkg/srv/Name` has the halves `pkg/srv/Name_Request` and `pkg/srv/Name_Response`,
//! the event type `pkg/srv/Name_Event` (`service_msgs/ServiceEventInfo info`,
//! `Name_Request[<=1] request`, `Name_Response[<=1] response`) and the service itself (fields
//! `request_message`, `response_message`, `event_message`). Actions are not supported.
//!
//! Not checked (rosidl would reject such a file, the hash ignores them): whether a default
//! value or constant value parses as its type.

use std::borrow::Cow;
use std::collections::BTreeMap;

use sha2::{Digest, Sha256};

/// Ids of `type_description_interfaces/msg/FieldType`.
pub mod field_type {
    pub const NESTED_TYPE: u8 = 1;
    pub const INT8: u8 = 2;
    pub const UINT8: u8 = 3;
    pub const INT16: u8 = 4;
    pub const UINT16: u8 = 5;
    pub const INT32: u8 = 6;
    pub const UINT32: u8 = 7;
    pub const INT64: u8 = 8;
    pub const UINT64: u8 = 9;
    pub const FLOAT: u8 = 10;
    pub const DOUBLE: u8 = 11;
    pub const BOOLEAN: u8 = 15;
    pub const BYTE: u8 = 16;
    pub const STRING: u8 = 17;
    pub const WSTRING: u8 = 18;
    pub const BOUNDED_STRING: u8 = 21;
    pub const BOUNDED_WSTRING: u8 = 22;
    /// Added to an element type's id for a fixed-size array (`T[N]`).
    pub const ARRAY_OFFSET: u8 = 48;
    /// Added for a bounded sequence (`T[<=N]`).
    pub const BOUNDED_SEQUENCE_OFFSET: u8 = 96;
    /// Added for an unbounded sequence (`T[]`).
    pub const UNBOUNDED_SEQUENCE_OFFSET: u8 = 144;
}

/// The member rosidl puts into a structure that has none.
pub const EMPTY_STRUCTURE_MEMBER: &str = "structure_needs_at_least_one_member";

/// What went wrong, with the type (and for parse errors the 1-based line of its text).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TypeHashError {
    #[error("{type_name}, line {line}: {reason}: `{text}`")]
    Parse { type_name: String, line: usize, text: String, reason: &'static str },
    #[error("{type_name}: field `{field}` has type `{nested}`, whose definition is not in the registry")]
    UnknownType { type_name: String, field: String, nested: String },
    #[error("no definition of `{0}` in the registry")]
    NotFound(String),
    #[error("`{name}` is not a ROS 2 type name ({reason}); expected package/msg/Name or package/srv/Name")]
    BadTypeName { name: String, reason: &'static str },
    #[error("{type_name}: a .srv needs exactly one `---` line, found {found}")]
    ServiceSeparator { type_name: String, found: usize },
    #[error("{type_name} contains itself: {path}")]
    Recursive { type_name: String, path: String },
}

type Result<T> = std::result::Result<T, TypeHashError>;

/// `type_description_interfaces/msg/FieldType`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldType {
    pub type_id: u8,
    /// Array size or sequence bound; 0 otherwise.
    pub capacity: u64,
    /// Bound of a bounded (w)string, also as the element of an array or sequence; 0 otherwise.
    pub string_capacity: u64,
    /// `pkg/msg/Name` of a nested type (also as element); empty otherwise.
    pub nested_type_name: String,
}

/// `type_description_interfaces/msg/Field`, without `default_value` (not part of the hash).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub field_type: FieldType,
}

/// `type_description_interfaces/msg/IndividualTypeDescription`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IndividualTypeDescription {
    pub type_name: String,
    pub fields: Vec<Field>,
}

/// `type_description_interfaces/msg/TypeDescription`: a type and all it references.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TypeDescription {
    pub type_description: IndividualTypeDescription,
    /// Every type reachable from `type_description`'s fields, sorted by `type_name`.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

impl TypeDescription {
    /// The exact text rosidl hashes. Names are validated to ASCII letters, digits, `_` and
    /// `/` when parsed, so no JSON escaping is ever needed.
    pub fn hash_json(&self) -> String {
        let mut out = String::from("{\"type_description\": ");
        write_individual(&mut out, &self.type_description);
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, td) in self.referenced_type_descriptions.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            write_individual(&mut out, td);
        }
        out.push_str("]}");
        out
    }

    /// The 32 hash bytes (what DDS user data and type_description_interfaces carry).
    pub fn hash_bytes(&self) -> [u8; 32] {
        Sha256::digest(self.hash_json().as_bytes()).into()
    }

    /// `RIHS01_<64 hex digits>`, as `ros2 topic info --verbose` prints it.
    pub fn type_hash(&self) -> String {
        let mut out = String::with_capacity(7 + 64);
        out.push_str("RIHS01_");
        for b in self.hash_bytes() {
            const HEX: &[u8; 16] = b"0123456789abcdef";
            out.push(char::from(HEX[usize::from(b >> 4)]));
            out.push(char::from(HEX[usize::from(b & 0xf)]));
        }
        out
    }
}

fn write_individual(out: &mut String, td: &IndividualTypeDescription) {
    use std::fmt::Write;
    out.push_str("{\"type_name\": \"");
    out.push_str(&td.type_name);
    out.push_str("\", \"fields\": [");
    for (i, f) in td.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let t = &f.field_type;
        // Writing to a String cannot fail.
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, t.type_id, t.capacity, t.string_capacity, t.nested_type_name
        );
    }
    out.push_str("]}");
}

/// Definitions by type name, to resolve nested types: `pkg/msg/Name` → `.msg` text and
/// `pkg/srv/Name` → `.srv` text (which also provides `Name_Request`, `Name_Response`, `Name_Event`).
#[derive(Clone, Debug, Default)]
pub struct Registry {
    msgs: BTreeMap<String, Cow<'static, str>>,
    srvs: BTreeMap<String, Cow<'static, str>>,
}

impl Registry {
    /// No definitions at all.
    pub fn empty() -> Self {
        Self::default()
    }

    /// Every definition this crate carries (see [`crate::MESSAGE_DEFINITIONS`]).
    pub fn builtin() -> Self {
        let mut r = Self::empty();
        for &(pkg, name, text) in crate::MESSAGE_DEFINITIONS {
            r.msgs.insert(format!("{pkg}/msg/{name}"), Cow::Borrowed(text));
        }
        for &(pkg, name, text) in crate::SERVICE_DEFINITIONS {
            r.srvs.insert(format!("{pkg}/srv/{name}"), Cow::Borrowed(text));
        }
        r
    }

    /// Adds (or replaces) a message definition, `type_name` being `pkg/msg/Name`.
    pub fn insert_msg(&mut self, type_name: &str, text: impl Into<Cow<'static, str>>) -> Result<()> {
        let parsed = TypeName::parse(type_name)?;
        if parsed.kind != "msg" {
            return Err(bad_name(type_name, "a message's kind must be `msg`"));
        }
        self.msgs.insert(type_name.to_owned(), text.into());
        Ok(())
    }

    /// Adds (or replaces) a service definition, `type_name` being `pkg/srv/Name`.
    pub fn insert_srv(&mut self, type_name: &str, text: impl Into<Cow<'static, str>>) -> Result<()> {
        let parsed = TypeName::parse(type_name)?;
        if parsed.kind != "srv" || parsed.name.contains('_') {
            return Err(bad_name(type_name, "a service's name must be `pkg/srv/Name`"));
        }
        self.srvs.insert(type_name.to_owned(), text.into());
        Ok(())
    }

    /// The `.msg` text of a registered message type (`pkg/msg/Name`).
    pub fn msg_text(&self, type_name: &str) -> Option<&str> {
        self.msgs.get(type_name).map(|t| t.as_ref())
    }

    /// Every type name [`Self::describe`] answers for, sorted (a service brings four).
    pub fn type_names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.msgs.keys().cloned().collect();
        for srv in self.srvs.keys() {
            names.push(srv.clone());
            for suffix in SERVICE_PARTS {
                names.push(format!("{srv}{suffix}"));
            }
        }
        names.sort();
        names
    }

    /// The full description of a registered type.
    pub fn describe(&self, type_name: &str) -> Result<TypeDescription> {
        let top = self.individual(type_name)?;
        self.complete(top)
    }

    /// The RIHS01 hash of a registered type.
    pub fn type_hash(&self, type_name: &str) -> Result<String> {
        Ok(self.describe(type_name)?.type_hash())
    }

    /// The description of a message given by its text (e.g. a [`crate::RosMessage`]), its
    /// nested types resolved from this registry.
    pub fn describe_text(&self, type_name: &str, text: &str) -> Result<TypeDescription> {
        let name = TypeName::parse(type_name)?;
        let fields = parse_fields(type_name, name.package, text, 1)?;
        self.complete(IndividualTypeDescription { type_name: type_name.to_owned(), fields })
    }

    /// One type's own fields, from a .msg, a .srv half, or synthesised for a service.
    fn individual(&self, type_name: &str) -> Result<IndividualTypeDescription> {
        let name = TypeName::parse(type_name)?;
        let fields = if let Some(text) = self.msgs.get(type_name) {
            parse_fields(type_name, name.package, text, 1)?
        } else if let Some(text) = self.srvs.get(type_name) {
            // Checks the text even though the service's own fields do not depend on it.
            split_service(type_name, text)?;
            vec![
                nested_field("request_message", format!("{type_name}_Request"), 0, 0),
                nested_field("response_message", format!("{type_name}_Response"), 0, 0),
                nested_field("event_message", format!("{type_name}_Event"), 0, 0),
            ]
        } else if let Some((srv, part)) = self.service_part(type_name) {
            let text = &self.srvs[srv];
            let (request, response, response_line) = split_service(srv, text)?;
            match part {
                "_Request" => parse_fields(type_name, name.package, request, 1)?,
                "_Response" => parse_fields(type_name, name.package, response, response_line)?,
                _ => vec![
                    nested_field("info", "service_msgs/msg/ServiceEventInfo".into(), 0, 0),
                    nested_field("request", format!("{srv}_Request"), field_type::BOUNDED_SEQUENCE_OFFSET, 1),
                    nested_field("response", format!("{srv}_Response"), field_type::BOUNDED_SEQUENCE_OFFSET, 1),
                ],
            }
        } else {
            return Err(TypeHashError::NotFound(type_name.to_owned()));
        };
        Ok(IndividualTypeDescription { type_name: type_name.to_owned(), fields })
    }

    /// `pkg/srv/Name_Request` → (`pkg/srv/Name`, `_Request`) when that service is registered.
    fn service_part<'a>(&self, type_name: &'a str) -> Option<(&'a str, &'static str)> {
        SERVICE_PARTS.iter().find_map(|&suffix| {
            let srv = type_name.strip_suffix(suffix)?;
            self.srvs.contains_key(srv).then_some((srv, suffix))
        })
    }

    /// Adds every type reachable from `top`, depth first, refusing recursive types.
    fn complete(&self, top: IndividualTypeDescription) -> Result<TypeDescription> {
        let mut referenced = BTreeMap::new();
        let mut path = vec![top.type_name.clone()];
        self.collect(&top, &mut referenced, &mut path)?;
        Ok(TypeDescription { type_description: top, referenced_type_descriptions: referenced.into_values().collect() })
    }

    fn collect(&self, td: &IndividualTypeDescription, referenced: &mut BTreeMap<String, IndividualTypeDescription>, path: &mut Vec<String>) -> Result<()> {
        for field in &td.fields {
            let nested = &field.field_type.nested_type_name;
            if nested.is_empty() || referenced.contains_key(nested) {
                continue;
            }
            if path.contains(nested) {
                return Err(TypeHashError::Recursive { type_name: path[0].clone(), path: format!("{} -> {nested}", path.join(" -> ")) });
            }
            let sub = self.individual(nested).map_err(|e| match e {
                TypeHashError::NotFound(_) => TypeHashError::UnknownType { type_name: td.type_name.clone(), field: field.name.clone(), nested: nested.clone() },
                other => other,
            })?;
            path.push(nested.clone());
            self.collect(&sub, referenced, path)?;
            path.pop();
            referenced.insert(nested.clone(), sub);
        }
        Ok(())
    }
}

const SERVICE_PARTS: [&str; 3] = ["_Request", "_Response", "_Event"];

fn nested_field(name: &str, nested: String, offset: u8, capacity: u64) -> Field {
    Field { name: name.to_owned(), field_type: FieldType { type_id: field_type::NESTED_TYPE + offset, capacity, string_capacity: 0, nested_type_name: nested } }
}

fn bad_name(name: &str, reason: &'static str) -> TypeHashError {
    TypeHashError::BadTypeName { name: name.to_owned(), reason }
}

/// `package/kind/Name`, validated as rosidl validates package and message names.
struct TypeName<'a> {
    package: &'a str,
    kind: &'a str,
    name: &'a str,
}

impl<'a> TypeName<'a> {
    fn parse(full: &'a str) -> Result<Self> {
        let mut parts = full.split('/');
        let (Some(package), Some(kind), Some(name), None) = (parts.next(), parts.next(), parts.next(), parts.next()) else {
            return Err(bad_name(full, "not three `/`-separated parts"));
        };
        if !is_lower_identifier(package) {
            return Err(bad_name(full, "invalid package name"));
        }
        let base = match kind {
            "msg" => name,
            // Service halves and events carry a `_Suffix` after the service's name.
            "srv" => SERVICE_PARTS.iter().find_map(|s| name.strip_suffix(s)).unwrap_or(name),
            _ => return Err(bad_name(full, "kind must be `msg` or `srv`")),
        };
        if !is_message_name(base) {
            return Err(bad_name(full, "invalid type name"));
        }
        Ok(Self { package, kind, name })
    }
}

/// rosidl's package and field names: `[a-z][a-z0-9_]*`, no `__`, no trailing `_`.
fn is_lower_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !s.contains("__")
        && !s.ends_with('_')
}

/// rosidl's message names: `[A-Z][A-Za-z0-9]*`.
fn is_message_name(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_uppercase()) && chars.all(|c| c.is_ascii_alphanumeric())
}

/// rosidl's constant names: `[A-Z][A-Z0-9_]*`, no `__`, no trailing `_`.
fn is_constant_name(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_uppercase())
        && chars.all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        && !s.contains("__")
        && !s.ends_with('_')
}

/// The request text, the response text and the response's first line number (1-based).
fn split_service<'t>(type_name: &str, text: &'t str) -> Result<(&'t str, &'t str, usize)> {
    let mut separators = Vec::new();
    let mut offset = 0;
    for (index, line) in text.split_inclusive('\n').enumerate() {
        if line.trim_end() == "---" {
            separators.push((index, offset, offset + line.len()));
        }
        offset += line.len();
    }
    match separators[..] {
        [(index, start, end)] => Ok((&text[..start], &text[end..], index + 2)),
        _ => Err(TypeHashError::ServiceSeparator { type_name: type_name.to_owned(), found: separators.len() }),
    }
}

/// The fields of a `.msg` text, as rosidl_adapter reads them; `first_line` numbers its lines.
fn parse_fields(type_name: &str, package: &str, text: &str, first_line: usize) -> Result<Vec<Field>> {
    let mut fields: Vec<Field> = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let err = |reason| TypeHashError::Parse { type_name: type_name.to_owned(), line: first_line + index, text: raw.trim().to_owned(), reason };
        let line = raw.split_once('#').map_or(raw, |(code, _comment)| code).trim();
        if line.is_empty() {
            continue;
        }
        let (type_text, rest) = line.split_once(char::is_whitespace).ok_or_else(|| err("a type without a name"))?;
        let rest = rest.trim_start();
        // rosidl_adapter: any `=` after the type makes the line a constant (not a member).
        if let Some((constant, _value)) = rest.split_once('=') {
            if !is_constant_name(constant.trim()) {
                return Err(err("invalid constant name"));
            }
            let ty = parse_type(type_text, package).map_err(err)?;
            if ty.nested_type_name.is_empty() && ty.type_id < field_type::ARRAY_OFFSET {
                continue;
            }
            return Err(err("a constant must have a primitive, non-array type"));
        }
        // The name, then an optional default value (ignored: not part of the hash).
        let name = rest.split_whitespace().next().unwrap_or(rest);
        if !is_lower_identifier(name) {
            return Err(err("invalid field name"));
        }
        if fields.iter().any(|f| f.name == name) {
            return Err(err("duplicate field name"));
        }
        let field_type = parse_type(type_text, package).map_err(err)?;
        fields.push(Field { name: name.to_owned(), field_type });
    }
    if fields.is_empty() {
        fields.push(Field {
            name: EMPTY_STRUCTURE_MEMBER.to_owned(),
            field_type: FieldType { type_id: field_type::UINT8, capacity: 0, string_capacity: 0, nested_type_name: String::new() },
        });
    }
    Ok(fields)
}

/// A positive decimal integer (array sizes and bounds).
fn parse_bound(s: &str) -> std::result::Result<u64, &'static str> {
    match s.parse::<u64>() {
        Ok(n) if n > 0 && s.bytes().all(|b| b.is_ascii_digit()) => Ok(n),
        _ => Err("an array size or bound must be a positive integer"),
    }
}

/// `T`, `T[N]`, `T[<=N]` or `T[]`, `T` a primitive, `string<=N`, `Name` or `pkg/Name`.
fn parse_type(text: &str, package: &str) -> std::result::Result<FieldType, &'static str> {
    let (element, offset, capacity) = match text.split_once('[') {
        None => (text, 0, 0),
        Some((element, array)) => {
            let inside = array.strip_suffix(']').ok_or("an array type must end with `]`")?;
            if inside.is_empty() {
                (element, field_type::UNBOUNDED_SEQUENCE_OFFSET, 0)
            } else if let Some(bound) = inside.strip_prefix("<=") {
                (element, field_type::BOUNDED_SEQUENCE_OFFSET, parse_bound(bound)?)
            } else {
                (element, field_type::ARRAY_OFFSET, parse_bound(inside)?)
            }
        }
    };
    let (base, string_capacity) = match element.split_once("<=") {
        Some((base @ ("string" | "wstring"), bound)) => (base, parse_bound(bound)?),
        Some(_) => return Err("only string and wstring take an upper bound `<=N`"),
        None => (element, 0),
    };
    let (id, nested_type_name) = match base {
        "bool" => (field_type::BOOLEAN, String::new()),
        "byte" => (field_type::BYTE, String::new()),
        // rosidl_adapter maps the legacy `char` to uint8.
        "char" | "uint8" => (field_type::UINT8, String::new()),
        "int8" => (field_type::INT8, String::new()),
        "int16" => (field_type::INT16, String::new()),
        "uint16" => (field_type::UINT16, String::new()),
        "int32" => (field_type::INT32, String::new()),
        "uint32" => (field_type::UINT32, String::new()),
        "int64" => (field_type::INT64, String::new()),
        "uint64" => (field_type::UINT64, String::new()),
        "float32" => (field_type::FLOAT, String::new()),
        "float64" => (field_type::DOUBLE, String::new()),
        "string" if string_capacity > 0 => (field_type::BOUNDED_STRING, String::new()),
        "string" => (field_type::STRING, String::new()),
        "wstring" if string_capacity > 0 => (field_type::BOUNDED_WSTRING, String::new()),
        "wstring" => (field_type::WSTRING, String::new()),
        nested => {
            // A bare name is in the definition's own package (no ROS 1 `Header` special case).
            let (pkg, name) = nested.split_once('/').unwrap_or((package, nested));
            if !is_lower_identifier(pkg) || !is_message_name(name) {
                return Err("unknown type (neither a primitive nor `Name` / `package/Name`)");
            }
            (field_type::NESTED_TYPE, format!("{pkg}/msg/{name}"))
        }
    };
    Ok(FieldType { type_id: id + offset, capacity, string_capacity, nested_type_name })
}
