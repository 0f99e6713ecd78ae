//! `--ros-args` as ROS 2 users type them: `-r from:=to` (also `__node:=` and `__ns:=`),
//! `--params-file FILE`, `-p name:=value`, `--log-level LEVEL`, ended by `--` or the end.
//! Everything outside the ROS section is the node's own command line (clap parses it).

use std::path::PathBuf;

use l04_params::NodeParamsSource;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum ArgsError {
    #[error("--ros-args: `{flag}` needs a value")]
    MissingValue { flag: String },
    #[error("--ros-args: `{arg}` is not `from:=to`")]
    NotAnAssignment { arg: String },
    #[error("--ros-args: unknown argument `{arg}` (known: -r/--remap, -p/--param, --params-file, --log-level)")]
    Unknown { arg: String },
}

/// The ROS section of a command line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RosArgs {
    pub node_name: Option<String>,
    pub namespace: Option<String>,
    /// Topic and service remaps `from → to`, in the order given.
    pub remaps: Vec<(String, String)>,
    pub params_files: Vec<PathBuf>,
    pub params: Vec<(String, String)>,
    pub log_level: Option<String>,
}

impl RosArgs {
    /// Splits `argv` (program name first) into the node's own arguments and the ROS ones.
    pub fn split(argv: impl IntoIterator<Item = String>) -> Result<(Vec<String>, RosArgs), ArgsError> {
        let mut own = Vec::new();
        let mut ros = RosArgs::default();
        let mut it = argv.into_iter();
        while let Some(arg) = it.next() {
            if arg != "--ros-args" {
                own.push(arg);
                continue;
            }
            while let Some(arg) = it.next() {
                let mut value = |flag: &str| it.next().ok_or_else(|| ArgsError::MissingValue { flag: flag.to_owned() });
                match arg.as_str() {
                    "--" => break,
                    "--ros-args" => {}
                    "-r" | "--remap" => {
                        let (from, to) = assignment(value(&arg)?)?;
                        match from.as_str() {
                            "__node" | "__name" => ros.node_name = Some(to),
                            "__ns" => ros.namespace = Some(to),
                            _ => ros.remaps.push((from, to)),
                        }
                    }
                    "--params-file" => ros.params_files.push(PathBuf::from(value(&arg)?)),
                    "-p" | "--param" => ros.params.push(assignment(value(&arg)?)?),
                    "--log-level" => ros.log_level = Some(value(&arg)?),
                    _ => return Err(ArgsError::Unknown { arg }),
                }
            }
        }
        Ok((own, ros))
    }

    /// The node's parameter sources: the `--params-file`s, or `default_file` when none was given.
    pub fn params_source(&self, default_file: PathBuf) -> NodeParamsSource {
        let files = if self.params_files.is_empty() { vec![default_file] } else { self.params_files.clone() };
        NodeParamsSource { files, overrides: self.params.clone() }
    }

    /// A topic or service name after the remaps. In the root namespace `/x` and `x` are the
    /// same name, so a remap matches either spelling.
    pub fn remap<'a>(&'a self, name: &'a str) -> &'a str {
        let bare = name.trim_start_matches('/');
        self.remaps.iter().rev().find(|(from, _)| from.trim_start_matches('/') == bare).map_or(name, |(_, to)| to.as_str())
    }
}

fn assignment(arg: String) -> Result<(String, String), ArgsError> {
    match arg.split_once(":=") {
        Some((from, to)) if !from.is_empty() => Ok((from.to_owned(), to.to_owned())),
        _ => Err(ArgsError::NotAnAssignment { arg }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn split(line: &str) -> Result<(Vec<String>, RosArgs), ArgsError> {
        RosArgs::split(line.split_whitespace().map(str::to_owned))
    }

    #[test]
    fn ros_section_is_split_from_the_node_arguments() {
        let (own, ros) = split(
            "pd --verbose --ros-args -r __node:=pd2 -r __ns:=/robot1 -r joint_states:=/js --params-file a.yaml \
             -p kp_scale:=0.5 --log-level debug -- --extra",
        )
        .unwrap();
        assert_eq!(own, ["pd", "--verbose", "--extra"]);
        assert_eq!(ros.node_name.as_deref(), Some("pd2"));
        assert_eq!(ros.namespace.as_deref(), Some("/robot1"));
        assert_eq!(ros.remaps, [("joint_states".to_owned(), "/js".to_owned())]);
        assert_eq!(ros.params_files, [PathBuf::from("a.yaml")]);
        assert_eq!(ros.params, [("kp_scale".to_owned(), "0.5".to_owned())]);
        assert_eq!(ros.log_level.as_deref(), Some("debug"));
        assert_eq!(ros.remap("joint_states"), "/js");
        assert_eq!(ros.remap("imu/data"), "imu/data");
    }

    #[test]
    fn bad_ros_arguments_are_errors_not_ignored() {
        assert_eq!(split("pd --ros-args -r oops").unwrap_err(), ArgsError::NotAnAssignment { arg: "oops".into() });
        assert_eq!(split("pd --ros-args --params-file").unwrap_err(), ArgsError::MissingValue { flag: "--params-file".into() });
        assert_eq!(split("pd --ros-args --enclave x").unwrap_err(), ArgsError::Unknown { arg: "--enclave".into() });
    }
}
