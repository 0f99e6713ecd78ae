//! A small YAML emitter that lays documents out the way yaml-cpp's `YAML::Dump` does, which is
//! what rosbag2 uses for `metadata.yaml`, the `rosbag2` MCAP metadata record and the channels'
//! `offered_qos_profiles`: block style, two-space indentation, a sequence under a key indented
//! by two more, `""` for an empty string, `~` for null, `[]` / `{}` for empty collections and no
//! newline after the last line.
//!
//! yaml_serde is used for parsing only: its emitter writes sequences flush with their key and
//! `''` for empty strings, which would make our files differ from rosbag2's for no reason.

/// A YAML value to emit; maps keep their insertion order (rosbag2's key order).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Node {
    Null,
    Bool(bool),
    Uint(u64),
    Str(String),
    Seq(Vec<Node>),
    Map(Vec<(String, Node)>),
}

impl Node {
    pub(crate) fn str(s: impl Into<String>) -> Self {
        Self::Str(s.into())
    }

    /// A map from `(key, value)` pairs, in the given order.
    pub(crate) fn map<const N: usize>(entries: [(&str, Node); N]) -> Self {
        Self::Map(entries.into_iter().map(|(k, v)| (k.to_owned(), v)).collect())
    }

    fn is_block(&self) -> bool {
        match self {
            Self::Seq(items) => !items.is_empty(),
            Self::Map(entries) => !entries.is_empty(),
            _ => false,
        }
    }
}

/// The document text of `node`, without a trailing newline (as yaml-cpp writes it).
pub(crate) fn dump(node: &Node) -> String {
    let mut out = String::new();
    if node.is_block() {
        emit_block(&mut out, node, 0);
    } else {
        emit_inline(&mut out, node);
    }
    out
}

/// Writes a non-empty map or sequence whose first line starts at the current position, the
/// following lines at `indent`.
fn emit_block(out: &mut String, node: &Node, indent: usize) {
    match node {
        Node::Map(entries) => {
            for (i, (key, value)) in entries.iter().enumerate() {
                if i > 0 {
                    newline(out, indent);
                }
                emit_string(out, key);
                out.push(':');
                if value.is_block() {
                    newline(out, indent + 2);
                    emit_block(out, value, indent + 2);
                } else {
                    out.push(' ');
                    emit_inline(out, value);
                }
            }
        }
        Node::Seq(items) => {
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    newline(out, indent);
                }
                out.push_str("- ");
                if item.is_block() {
                    emit_block(out, item, indent + 2);
                } else {
                    emit_inline(out, item);
                }
            }
        }
        other => emit_inline(out, other),
    }
}

fn newline(out: &mut String, indent: usize) {
    out.push('\n');
    out.extend(std::iter::repeat_n(' ', indent));
}

fn emit_inline(out: &mut String, node: &Node) {
    match node {
        Node::Null => out.push('~'),
        Node::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
        Node::Uint(n) => out.push_str(&n.to_string()),
        Node::Str(s) => emit_string(out, s),
        Node::Seq(_) => out.push_str("[]"),
        Node::Map(_) => out.push_str("{}"),
    }
}

/// Plain when that is unambiguous (every name rosbag2 writes is), double-quoted otherwise.
fn emit_string(out: &mut String, s: &str) {
    if is_plain(s) {
        out.push_str(s);
        return;
    }
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", u32::from(c))),
            c => out.push(c),
        }
    }
    out.push('"');
}

/// Conservative: topic names, type names, hashes, file names and distro names stay plain;
/// anything a YAML reader could take for another type (a number, a bool, null) or that holds
/// an indicator character is quoted. yaml-cpp leaves number-like strings plain, which a Python
/// reader then reads back as numbers: quoting them is the safer of the two.
fn is_plain(s: &str) -> bool {
    let Some(first) = s.chars().next() else { return false };
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/' | ':');
    if !(first.is_ascii_alphanumeric() || matches!(first, '_' | '/' | '.')) || !s.chars().all(allowed) {
        return false;
    }
    if s.ends_with(':') {
        return false;
    }
    let lower = s.to_ascii_lowercase();
    if matches!(lower.as_str(), "true" | "false" | "yes" | "no" | "on" | "off" | "y" | "n" | "null") {
        return false;
    }
    // Numbers in any YAML 1.1/1.2 spelling (`1e3`, `.5`, `0x1f`, `0o17`, `.inf`, `1_000`).
    let digits = lower.replace('_', "");
    let looks_numeric = digits.parse::<f64>().is_ok()
        || digits.starts_with("0x")
        || digits.starts_with("0o")
        || matches!(digits.trim_start_matches(['-', '+']), ".inf" | ".nan");
    !looks_numeric
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_layout_matches_yaml_cpp() {
        // The shape of a rosbag2 metadata.yaml: a sequence under a key is indented by two,
        // the keys of a map inside a sequence item line up after the "- ".
        let doc = Node::map([(
            "info",
            Node::map([
                ("version", Node::Uint(9)),
                ("empty", Node::str("")),
                ("list", Node::Seq(vec![Node::map([("a", Node::map([("b", Node::Uint(1))])), ("c", Node::Bool(false))])])),
                ("none", Node::Seq(vec![])),
                ("nothing", Node::Null),
                ("files", Node::Seq(vec![Node::str("bag_0.mcap")])),
            ]),
        )]);
        let expected =
            "info:\n  version: 9\n  empty: \"\"\n  list:\n    - a:\n        b: 1\n      c: false\n  none: []\n  nothing: ~\n  files:\n    - bag_0.mcap";
        assert_eq!(dump(&doc), expected);
    }

    #[test]
    fn ambiguous_strings_are_quoted() {
        for s in ["", "true", "No", "~", "12", "-3.5", "1e3", "0x1f", ".inf", "a b", "a: b", "#x", "x\"y", "key:"] {
            assert!(!is_plain(s), "{s:?} must be quoted");
        }
        for s in ["/joint_states", "sensor_msgs/msg/JointState", "RIHS01_a13e", "bag_0.mcap", "kilted", "cdr", "a:b"] {
            assert!(is_plain(s), "{s:?} should stay plain");
        }
        let mut out = String::new();
        emit_string(&mut out, "say \"hi\"\n");
        assert_eq!(out, "\"say \\\"hi\\\"\\n\"");
    }
}
