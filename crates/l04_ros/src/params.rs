//! ROS 2 parameter services for the nodes (`ros2 param list/get/set`): every node declares
//! its parameters (flattened, dotted names, from the YAML it loaded) so they can be read; the
//! names a node lists as *tunable* may also be set while it runs, and reach the node's loop
//! through [`ParamUpdates`]. Every other set is refused with a reason: most parameters take
//! effect only at start-up, and a silently ignored set would be worse than a refusal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};

use ros2_client::ParameterValue;
use serde::Serialize;
use yaml_serde::Value;

/// A node's parameters as ROS 2 parameters: dotted names, scalar or array values.
/// Sequences of mappings (e.g. fake_hw's `pushes`) are declared as their YAML text.
pub fn flatten<T: Serialize>(params: &T) -> Vec<(String, ParameterValue)> {
    let mut out = Vec::new();
    if let Ok(Value::Mapping(m)) = yaml_serde::to_value(params) {
        walk("", &Value::Mapping(m), &mut out);
    }
    out
}

fn walk(prefix: &str, v: &Value, out: &mut Vec<(String, ParameterValue)>) {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                let key = k.as_str().map_or_else(|| format!("{k:?}"), str::to_owned);
                let name = if prefix.is_empty() { key } else { format!("{prefix}.{key}") };
                walk(&name, v, out);
            }
        }
        other => out.push((prefix.to_owned(), to_parameter(other))),
    }
}

fn to_parameter(v: &Value) -> ParameterValue {
    match v {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_i64() || n.is_u64() => ParameterValue::Integer(n.as_i64().unwrap_or(i64::MAX)),
        Value::Number(n) => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items) if items.iter().all(|i| matches!(i, Value::Number(_))) => {
            ParameterValue::DoubleArray(items.iter().filter_map(Value::as_f64).collect())
        }
        Value::Sequence(items) if items.iter().all(Value::is_string) => {
            ParameterValue::StringArray(items.iter().filter_map(|i| i.as_str().map(str::to_owned)).collect())
        }
        other => ParameterValue::String(yaml_serde::to_string(other).unwrap_or_default().trim().to_owned()),
    }
}

/// Sets of tunable parameters, for the node's loop to apply between ticks.
pub struct ParamUpdates {
    rx: Receiver<(String, ParameterValue)>,
}

impl ParamUpdates {
    /// The next pending set, if any (non-blocking).
    pub fn next(&self) -> Option<(String, ParameterValue)> {
        self.rx.try_recv().ok()
    }
}

/// Declared parameters plus which of them may change at run time.
pub struct Declared {
    pub values: Vec<(String, ParameterValue)>,
    pub tunable: &'static [&'static str],
}

impl Declared {
    pub fn read_only(values: Vec<(String, ParameterValue)>) -> Self {
        Self { values, tunable: &[] }
    }

    /// The validator and set action for `NodeOptions`, and the receiving end.
    pub(crate) fn into_hooks(self) -> (Vec<(String, ParameterValue)>, Box<Hook>, Box<Hook>, ParamUpdates, Arc<AtomicBool>) {
        let started = Arc::new(AtomicBool::new(false));
        let (tx, rx): (Sender<(String, ParameterValue)>, _) = channel();
        let tx = Mutex::new(tx);
        let tunable = self.tunable;
        let is_started = Arc::clone(&started);
        let validator = Box::new(move |name: &str, _value: &ParameterValue| {
            // Declared values are validated once at construction: accept those.
            if !is_started.load(Ordering::SeqCst) || tunable.contains(&name) || name == "use_sim_time" {
                Ok(())
            } else {
                Err(format!("`{name}` is read at start-up only (tunable: {}); restart with -p {name}:=...", tunable.join(", ")))
            }
        });
        let is_started = Arc::clone(&started);
        let action = Box::new(move |name: &str, value: &ParameterValue| {
            if is_started.load(Ordering::SeqCst) && tunable.contains(&name) {
                let _ = tx.lock().map(|tx| tx.send((name.to_owned(), value.clone())));
            }
            Ok(())
        });
        (self.values, validator, action, ParamUpdates { rx }, started)
    }
}

/// ros2-client's validator / set-action signature: `Err(reason)` refuses the set.
pub(crate) type Hook = dyn Fn(&str, &ParameterValue) -> Result<(), String> + Send + Sync;

/// A parameter value as f64 (Integer or Double), for numeric tunables.
pub fn as_f64(value: &ParameterValue) -> Option<f64> {
    match value {
        ParameterValue::Double(v) => Some(*v),
        ParameterValue::Integer(v) => Some(*v as f64),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct P {
        rate_hz: f64,
        on: bool,
        n: u32,
        watchdog: W,
        list: Vec<f64>,
    }
    #[derive(Serialize)]
    struct W {
        timeout_s: f64,
    }

    #[test]
    fn nested_params_flatten_to_dotted_ros_parameters() {
        let p = P { rate_hz: 1.5, on: true, n: 3, watchdog: W { timeout_s: 0.02 }, list: vec![1.0, 2.0] };
        let f = flatten(&p);
        assert!(f.contains(&("rate_hz".into(), ParameterValue::Double(1.5))));
        assert!(f.contains(&("on".into(), ParameterValue::Boolean(true))));
        assert!(f.contains(&("n".into(), ParameterValue::Integer(3))));
        assert!(f.contains(&("watchdog.timeout_s".into(), ParameterValue::Double(0.02))));
        assert!(f.contains(&("list".into(), ParameterValue::DoubleArray(vec![1.0, 2.0]))));
    }

    #[test]
    fn only_tunables_change_after_start_and_reach_the_loop() {
        let declared = Declared { values: vec![("kp_scale".into(), ParameterValue::Double(1.0))], tunable: &["kp_scale"] };
        let (_values, validator, action, updates, started) = declared.into_hooks();
        // Construction-time validation and action: accepted, nothing sent.
        assert!(validator("tilt_limit_rad", &ParameterValue::Double(0.6)).is_ok());
        action("kp_scale", &ParameterValue::Double(1.0)).unwrap();
        assert!(updates.next().is_none());
        started.store(true, Ordering::SeqCst);
        let refused = validator("tilt_limit_rad", &ParameterValue::Double(0.9)).unwrap_err();
        assert!(refused.contains("start-up only"), "{refused}");
        assert!(validator("kp_scale", &ParameterValue::Double(0.5)).is_ok());
        action("kp_scale", &ParameterValue::Double(0.5)).unwrap();
        assert_eq!(updates.next(), Some(("kp_scale".into(), ParameterValue::Double(0.5))));
    }
}
