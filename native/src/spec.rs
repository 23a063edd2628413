//! The spec a controller is made from ([`ControllerSpec`]): the run's constants, the MRV's
//! start, and the resolved scenario as sorted dotted-key parameters and as JSON. The strings
//! live as long as the controller, which may keep the pointers.

use std::ffi::{CString, c_char};

use ipc::controller::{CONTROLLER_ABI_VERSION, ControllerSpec, Param};

/// What the agent knows of its run when it makes its controller.
#[derive(Debug, Clone)]
pub struct SpecInput<'a> {
    pub run: &'a str,
    pub id: u32,
    pub constants: ipc::RunConstants,
    pub pose: [f64; 3],
    pub estimate: [f64; 3],
    pub covariance_diagonal: [f64; 3],
    /// The resolved scenario (`serde_json::to_value(&scenario)`).
    pub scenario: &'a serde_json::Value,
}

impl<'a> SpecInput<'a> {
    /// MRV `id`'s input in a run of `scenario` (`json`: the same scenario as JSON) whose MRVs
    /// number `mrv_count`.
    pub fn of_mrv(
        run: &'a str,
        scenario: &model::Scenario,
        json: &'a serde_json::Value,
        id: u32,
        start: &model::initial::MrvStart,
        mrv_count: u32,
    ) -> Self {
        Self {
            run,
            id,
            constants: ipc::RunConstants::of(scenario, mrv_count),
            pose: [start.pose.x, start.pose.y, start.pose.z],
            estimate: [start.estimate.x, start.estimate.y, start.estimate.z],
            covariance_diagonal: start.covariance,
            scenario: json,
        }
    }
}

/// A [`ControllerSpec`] and the memory its pointers point into.
pub struct OwnedSpec {
    spec: ControllerSpec,
    _params: Vec<Param>,
    _strings: Vec<CString>,
}

impl OwnedSpec {
    pub fn new(input: &SpecInput<'_>) -> Self {
        let mut leaves = Vec::new();
        flatten(input.scenario, &mut String::new(), &mut leaves);
        leaves.sort_by(|a, b| a.0.cmp(&b.0));
        let mut strings = Vec::with_capacity(2 * leaves.len() + 2);
        let mut keep = |s: String| -> *const c_char {
            // A NUL inside a scenario string cannot be passed on: it is cut there.
            let c = CString::new(s).unwrap_or_else(|e| {
                let n = e.nul_position();
                CString::new(&e.into_vec()[..n]).expect("no NUL before the first one")
            });
            let p = c.as_ptr();
            // The CString's heap buffer does not move when the vector grows.
            strings.push(c);
            p
        };
        let params: Vec<Param> = leaves
            .into_iter()
            .map(|(key, text, number)| Param {
                key: keep(key),
                text: keep(text),
                number: number.unwrap_or(f64::NAN),
                is_number: u32::from(number.is_some()),
                _pad: 0,
            })
            .collect();
        let scenario_json = keep(input.scenario.to_string());
        let run = keep(input.run.to_string());
        let spec = ControllerSpec {
            abi_version: CONTROLLER_ABI_VERSION,
            protocol: ipc::PROTOCOL_VERSION,
            id: input.id,
            mrv_count: input.constants.mrv_count,
            ticks: input.constants.ticks,
            dt: input.constants.dt,
            max_track_rate: input.constants.limits.max_track_rate,
            message_bytes: input.constants.limits.message_bytes,
            n_params: params.len() as u32,
            pose: input.pose,
            estimate: input.estimate,
            covariance_diagonal: input.covariance_diagonal,
            params: params.as_ptr(),
            scenario_json,
            run,
        };
        Self { spec, _params: params, _strings: strings }
    }

    pub fn spec(&self) -> &ControllerSpec {
        &self.spec
    }

    /// The parameters as (key, text, number), read back through their pointers.
    #[cfg(test)]
    fn params(&self) -> Vec<(String, String, Option<f64>)> {
        // SAFETY: `params` and its strings are owned by `self`.
        let params = unsafe { std::slice::from_raw_parts(self.spec.params, self.spec.n_params as usize) };
        let text = |p: *const c_char| unsafe { std::ffi::CStr::from_ptr(p) }.to_string_lossy().into_owned();
        params.iter().map(|p| (text(p.key), text(p.text), (p.is_number == 1).then_some(p.number))).collect()
    }
}

/// Every scalar under `v` as (dotted key, text, number); nulls (unset options) are left out.
fn flatten(v: &serde_json::Value, key: &mut String, out: &mut Vec<(String, String, Option<f64>)>) {
    use serde_json::Value;
    let at = key.len();
    match v {
        Value::Object(m) => {
            for (k, v) in m {
                if !key.is_empty() {
                    key.push('.');
                }
                key.push_str(k);
                flatten(v, key, out);
                key.truncate(at);
            }
        }
        Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                key.push_str(&format!("[{i}]"));
                flatten(v, key, out);
                key.truncate(at);
            }
        }
        Value::Null => {}
        Value::Bool(b) => out.push((key.clone(), b.to_string(), Some(f64::from(u8::from(*b))))),
        Value::Number(n) => out.push((key.clone(), n.to_string(), n.as_f64())),
        Value::String(s) => out.push((key.clone(), s.clone(), None)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scenario_becomes_sorted_dotted_keys() {
        let scenario = serde_json::json!({
            "control": {"k1": 0.25, "cooperation": "relay", "repulsion": true, "prescribed_rates": [1.5, -2.0]},
            "comms": {"range": null},
            "dt": 0.05
        });
        let input = SpecInput {
            run: "r",
            id: 3,
            constants: ipc::RunConstants {
                mrv_count: 40,
                ticks: 10,
                dt: 0.05,
                limits: ipc::ReplyLimits { max_track_rate: 100.0, message_bytes: 0, declared_modes: 0 },
            },
            pose: [1.0, 2.0, 3.0],
            estimate: [0.0; 3],
            covariance_diagonal: [0.0; 3],
            scenario: &scenario,
        };
        let owned = OwnedSpec::new(&input);
        let keys: Vec<_> = owned.params();
        let want = [
            ("control.cooperation", "relay", None),
            ("control.k1", "0.25", Some(0.25)),
            ("control.prescribed_rates[0]", "1.5", Some(1.5)),
            ("control.prescribed_rates[1]", "-2.0", Some(-2.0)),
            ("control.repulsion", "true", Some(1.0)),
            ("dt", "0.05", Some(0.05)),
        ];
        let got: Vec<_> = keys.iter().map(|(k, t, n)| (k.as_str(), t.as_str(), *n)).collect();
        assert_eq!(got, want);
        assert_eq!((owned.spec().id, owned.spec().n_params, owned.spec().pose), (3, 6, [1.0, 2.0, 3.0]));
    }
}
