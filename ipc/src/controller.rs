//! The C ABI of a controller library (`mrv-agent --controller LIB.so`): the spec a controller
//! is made from, the reply it fills each tick, and the names of the functions the library
//! exports. Declared here, beside the wire messages it passes on (the sample and the inbox are
//! handed to the library in place, as [`crate::SensorSample`] and [`crate::Inbox`]), and
//! generated into `ipc/include/mrv_controller.h` ([`c_header`]; `swarm protocol --emit
//! controller`), which a test compares with the checked-in copy.

use std::ffi::c_char;
use std::fmt::Write as _;

use crate::layout::{Layout, c_struct_body, layout, plain, wire_struct};
use crate::msg::{Command, Kind, MAX_MESSAGE_BYTES, MAX_VALUES, Mode};

/// The version of this ABI, returned by the library's [`SYMBOL_ABI_VERSION`]; bumped with any
/// change to a struct or a function below (a change of the wire layout bumps
/// [`crate::PROTOCOL_VERSION`], which the library returns from [`SYMBOL_PROTOCOL_VERSION`]).
pub const CONTROLLER_ABI_VERSION: u32 = 2;

/// `uint32_t mrv_controller_abi_version(void)`: the [`CONTROLLER_ABI_VERSION`] the library was
/// built against (`MRV_CONTROLLER_ABI()` defines it).
pub const SYMBOL_ABI_VERSION: &str = "mrv_controller_abi_version";
/// `uint32_t mrv_controller_protocol_version(void)`: the wire protocol of the `mrv_protocol.h`
/// the library was built against (`MRV_CONTROLLER_ABI()` defines it).
pub const SYMBOL_PROTOCOL_VERSION: &str = "mrv_controller_protocol_version";
/// `void* mrv_controller_new(const struct mrv_controller_spec*, char* why, size_t why_len)`.
pub const SYMBOL_NEW: &str = "mrv_controller_new";
/// `int32_t mrv_controller_step(void*, const struct mrv_sensor_sample*, const struct mrv_inbox*, struct mrv_reply*)`.
pub const SYMBOL_STEP: &str = "mrv_controller_step";
/// `void mrv_controller_free(void*)`.
pub const SYMBOL_FREE: &str = "mrv_controller_free";
/// `int32_t mrv_controller_declare(void*, struct mrv_declaration*)`: optional; the values and
/// modes of the controller's own ([`crate::Declaration`]).
pub const SYMBOL_DECLARE: &str = "mrv_controller_declare";

/// Bytes of the `why` buffer `mrv_controller_new` may write its refusal into.
pub const REFUSAL_BYTES: usize = 512;

wire_struct! {
    doc = "One parameter of the resolved scenario, for a controller that reads its gains by name \
           (`mrv_param_number(spec, \"control.k1\", 0.0)`).";
    #[derive(Debug, Clone, Copy)]
    pub struct Param {
        /// The dotted key, as `--set` spells it: `control.k1`, `vehicle.track_base`; an array's
        /// elements as `control.prescribed_rates[0]`.
        pub key: *const c_char,
        /// The value as text: a string without its quotes, a number in shortest round-trip form,
        /// `true` or `false`.
        pub text: *const c_char,
        /// The value as a number: a number as it is, `true` 1 and `false` 0; NaN for a string.
        pub number: f64,
        /// 1 when `number` holds the value (a number or a boolean), 0 for a string.
        pub is_number: u32,
        pub _pad: u32,
    }
}

wire_struct! {
    doc = "What `mrv_controller_new` is given: the MRV, the run's constants and bounds, its start, \
           and the resolved scenario (as parameters and as JSON). Every pointer stays valid until \
           `mrv_controller_free`.";
    #[derive(Debug, Clone, Copy)]
    pub struct ControllerSpec {
        /// `MRV_CONTROLLER_ABI_VERSION` of the calling `mrv-agent`.
        pub abi_version: u32,
        /// `MRV_PROTOCOL_VERSION` of the calling `mrv-agent` (the layout of the sample and inbox).
        pub protocol: u32,
        /// This MRV's id.
        pub id: u32,
        /// MRVs in the run (ids `0..mrv_count`).
        pub mrv_count: u32,
        /// Ticks of the run.
        pub ticks: u64,
        /// Time step (s).
        pub dt: f64,
        /// The largest `|track rate|` a reply may have (rad/s): a larger one is held.
        pub max_track_rate: f64,
        /// `comms.message_bytes`: the longest message a reply may carry (0: messages are off).
        pub message_bytes: u32,
        /// Entries of `params`.
        pub n_params: u32,
        /// This MRV's true start pose `(x, y, θ)`.
        pub pose: [f64; 3],
        /// Its initial estimate `p̂₀`.
        pub estimate: [f64; 3],
        /// Diagonal of its `P₀`.
        pub covariance_diagonal: [f64; 3],
        /// Every scalar of the resolved scenario, sorted by key.
        pub params: *const Param,
        /// The resolved scenario as JSON (the `scenario` of `spec.json`), NUL-terminated.
        pub scenario_json: *const c_char,
        /// The run id.
        pub run: *const c_char,
    }
}

wire_struct! {
    doc = "What `mrv_controller_step` fills for one tick: the track rates to apply over \
           `[t_k, t_{k+1}]` and what the world records. `mrv-agent` clears it before each call \
           (zeros, `mode` `MRV_MODE_BLIND`), sends it as the tick's `mrv_command`, and holds the \
           last valid reply instead when it is one the world would drop.";
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Reply {
        /// Commanded track rates `ω = (ω_r, ω_l)` (rad/s).
        pub track_rates: [f64; 2],
        /// The controller's estimate `(x̂, ŷ, θ̂)`, for the record.
        pub estimate: [f64; 3],
        /// Upper triangle of its covariance: `xx, xy, xθ, yy, yθ, θθ`.
        pub covariance: [f64; 6],
        /// Normalised innovation squared of this tick's update; 0 when there was none.
        pub nis: f64,
        /// Dimension of this tick's measurement update (0-3).
        pub update_dim: u32,
        /// 1 if the MRV sees the target: its can-see beacon.
        pub beacon: u8,
        /// A `mrv_mode` an agent may send (`MRV_AGENT_MODES`).
        pub mode: u8,
        pub _pad: [u8; 2],
        /// Bytes of `message` to send to the neighbours (`comms`; at most `message_bytes`).
        pub message_len: u32,
        pub _pad2: u32,
        /// The payload for the neighbours.
        pub message: [u8; MAX_MESSAGE_BYTES],
        /// Entries of `values` (`mrv-agent` sets it to the declared count before each call).
        pub n_values: u32,
        pub _pad3: u32,
        /// The declared values this tick (`mrv_controller_declare`), in its order; `mrv-agent`
        /// sets them NaN (none this tick) before each call.
        pub values: [f64; MAX_VALUES],
    }
}

impl Default for Reply {
    fn default() -> Self {
        Self {
            track_rates: [0.0; 2],
            estimate: [0.0; 3],
            covariance: [0.0; 6],
            nis: 0.0,
            update_dim: 0,
            beacon: 0,
            mode: Mode::Blind as u8,
            _pad: [0; 2],
            message_len: 0,
            _pad2: 0,
            message: [0; MAX_MESSAGE_BYTES],
            n_values: 0,
            _pad3: 0,
            values: [0.0; MAX_VALUES],
        }
    }
}

impl Reply {
    /// The tick's command of MRV `id` for the sample of `tick`, as the world receives it (the
    /// run token, protocol and times are the agent loop's to stamp). A `message_len` longer
    /// than the payload array is passed on as it is, so that the world's check names it.
    pub fn to_command(&self, id: u32, tick: u64) -> Command {
        let mut c = Command::default();
        c.header.tick = tick;
        c.header.sender = id;
        c.header.kind = Kind::Command as u32;
        c.track_rates = self.track_rates;
        c.estimate = self.estimate;
        c.covariance = self.covariance;
        c.nis = self.nis;
        c.update_dim = self.update_dim;
        c.beacon = self.beacon;
        c.mode = self.mode;
        c.message_len = self.message_len;
        let n = (self.message_len as usize).min(MAX_MESSAGE_BYTES);
        c.message[..n].copy_from_slice(&self.message[..n]);
        c.n_values = self.n_values;
        c.values = self.values;
        c
    }

    /// A cleared reply for a controller that declared `n` values: zeros, mode blind, the
    /// values NaN (none this tick).
    pub fn cleared(n: usize) -> Self {
        let mut r = Self::default();
        let n = n.min(MAX_VALUES);
        r.n_values = n as u32;
        r.values[..n].fill(f64::NAN);
        r
    }
}

/// The ABI's structs, each after the structs it points to.
pub fn structs() -> Vec<Layout> {
    vec![layout::<Param>(), layout::<ControllerSpec>(), layout::<Reply>()]
}

/// The functions a controller library exports, with their C prototypes and docs.
const FUNCTIONS: [(&str, &str, &str); 6] = [
    (
        SYMBOL_ABI_VERSION,
        "uint32_t mrv_controller_abi_version(void)",
        "The MRV_CONTROLLER_ABI_VERSION the library was built against (define it with MRV_CONTROLLER_ABI()).",
    ),
    (
        SYMBOL_PROTOCOL_VERSION,
        "uint32_t mrv_controller_protocol_version(void)",
        "The MRV_PROTOCOL_VERSION of the mrv_protocol.h the library was built against (MRV_CONTROLLER_ABI()).",
    ),
    (
        SYMBOL_NEW,
        "void* mrv_controller_new(const struct mrv_controller_spec* spec, char* why, size_t why_len)",
        "Makes MRV spec->id's controller, once, before its first sample. NULL refuses the run (a scenario \
         the controller cannot run): write the reason into why (why_len bytes, NUL-terminated) and \
         mrv-agent exits 2 with it.",
    ),
    (
        SYMBOL_STEP,
        "int32_t mrv_controller_step(void* controller, const struct mrv_sensor_sample* sample, const struct mrv_inbox* inbox, struct mrv_reply* reply)",
        "One tick: fill reply from sample (read in place from shared memory) and inbox (the neighbours' \
         messages; NULL when comms.message_bytes is 0 or none arrived this tick), return 0. Any other \
         return is a failed step: the MRV holds its last valid reply (held = step_error). Never keep the \
         pointers past the call.",
    ),
    (SYMBOL_FREE, "void mrv_controller_free(void* controller)", "Frees the controller at the end of the run."),
    (
        SYMBOL_DECLARE,
        "int32_t mrv_controller_declare(void* controller, struct mrv_declaration* declaration)",
        "Optional (a library without it declares nothing). Called once after mrv_controller_new: \
         fill declaration with the values each reply carries and the modes of the controller's own \
         (mrv_declare_value, mrv_declare_mode), return 0. A declaration that breaks the rules refuses the run \
         (mrv-agent exits 2 naming the entry). Then mrv-agent sets reply->n_values to the count and every value \
         NaN before each step.",
    ),
];

/// The C header of the controller ABI (`ipc/include/mrv_controller.h`).
pub fn c_header() -> String {
    let mut h = String::new();
    h += "/*\n * mrv-swarm controller ABI: what `mrv-agent --controller LIB.so` calls (generated by\n \
          * `swarm protocol --emit controller` from ipc/src/controller.rs; do not edit: a test compares\n \
          * this file with the output). See docs/your-agent.md, \"C and C++\".\n *\n \
          * A controller library exports the five functions below; mrv-agent does the protocol (join,\n \
          * ports, hello, wake-ups, stop) and calls mrv_controller_step once per tick with the sample\n \
          * in place. Build it with `cc -O2 -ffp-contract=off -shared -fPIC` (no fused multiply-add, so\n \
          * that its arithmetic is the Rust agent's, operation for operation).\n */\n";
    h += "#ifndef MRV_CONTROLLER_H\n#define MRV_CONTROLLER_H\n\n#include <stddef.h>\n#include <stdint.h>\n#include <string.h>\n\n#include \"mrv_protocol.h\"\n\n";
    h += "#ifdef __cplusplus\nextern \"C\" {\n#endif\n";
    let _ = write!(
        h,
        "\n/* The version of this ABI: mrv_controller_abi_version returns it. */\n#define MRV_CONTROLLER_ABI_VERSION {CONTROLLER_ABI_VERSION}u\n"
    );
    let _ = write!(
        h,
        "\n/* Bytes of the refusal buffer mrv_controller_new may write (why_len). */\n#define MRV_REFUSAL_BYTES {REFUSAL_BYTES}u\n"
    );
    for s in structs() {
        let _ = write!(
            h,
            "\n/* {} {} bytes. */\nstruct mrv_{} {{\n",
            plain(&[s.doc]),
            crate::layout::bytes(s.size),
            crate::layout::snake(s.name)
        );
        c_struct_body(&mut h, s.fields);
    }
    h += "\n/* Exported with default visibility from a library built with -fvisibility=hidden. */\n\
          #define MRV_EXPORT __attribute__((visibility(\"default\")))\n";
    for (_, proto, doc) in FUNCTIONS {
        let _ = write!(h, "\n/* {doc} */\nMRV_EXPORT {proto};\n");
    }
    h += HELPERS;
    h += "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* MRV_CONTROLLER_H */\n";
    h
}

/// The header's hand-written part: the version functions' definitions and the parameter lookups.
const HELPERS: &str = r#"
/* Defines mrv_controller_abi_version and mrv_controller_protocol_version: write it once in the
 * library, at file scope. */
#define MRV_CONTROLLER_ABI()                                                                   \
    MRV_EXPORT uint32_t mrv_controller_abi_version(void) { return MRV_CONTROLLER_ABI_VERSION; } \
    MRV_EXPORT uint32_t mrv_controller_protocol_version(void) { return MRV_PROTOCOL_VERSION; }

/* Copies at most n bytes of text into a NUL-padded field; -1 if it does not fit. */
static inline int mrv_fill_name(uint8_t* field, size_t n, const char* text) {
    size_t len = strlen(text);
    if (len > n) return -1;
    memset(field, 0, n);
    memcpy(field, text, len);
    return 0;
}

/* Declares the next value (name: a-z, 0-9, _; unit: may be ""), in mrv_controller_declare: its
 * index in reply->values, or -1 when there is no room or the name or unit is too long (mrv-agent
 * checks the rest and names what is wrong). */
static inline int mrv_declare_value(struct mrv_declaration* d, const char* name, const char* unit) {
    if (d->n_values >= MRV_MAX_VALUES) return -1;
    struct mrv_value_name* v = &d->values[d->n_values];
    if (mrv_fill_name(v->name, sizeof v->name, name) != 0 || mrv_fill_name(v->unit, sizeof v->unit, unit) != 0) return -1;
    return (int)d->n_values++;
}

/* Declares the next mode of the controller's own: its reply->mode value, or -1. */
static inline int mrv_declare_mode(struct mrv_declaration* d, const char* name) {
    if (d->n_modes >= MRV_MAX_DECLARED_MODES) return -1;
    if (mrv_fill_name(d->modes[d->n_modes].name, sizeof d->modes[d->n_modes].name, name) != 0) return -1;
    return (int)(MRV_FIRST_DECLARED_MODE + d->n_modes++);
}

/* The parameter of the spec with this dotted key, or NULL (the keys are sorted). */
static inline const struct mrv_param* mrv_param_find(const struct mrv_controller_spec* spec, const char* key) {
    uint32_t lo = 0, hi = spec->n_params;
    while (lo < hi) {
        uint32_t mid = lo + (hi - lo) / 2;
        int c = strcmp(spec->params[mid].key, key);
        if (c == 0) return &spec->params[mid];
        if (c < 0) lo = mid + 1; else hi = mid;
    }
    return NULL;
}

/* The parameter as a number (a boolean as 1 or 0), or fallback when it is missing or a string. */
static inline double mrv_param_number(const struct mrv_controller_spec* spec, const char* key, double fallback) {
    const struct mrv_param* p = mrv_param_find(spec, key);
    return p && p->is_number ? p->number : fallback;
}

/* The parameter as text (a string without quotes, a number, true or false), or fallback. */
static inline const char* mrv_param_text(const struct mrv_controller_spec* spec, const char* key, const char* fallback) {
    const struct mrv_param* p = mrv_param_find(spec, key);
    return p ? p->text : fallback;
}
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reply_becomes_the_command_the_world_checks() {
        let mut r = Reply { track_rates: [1.0, -2.0], beacon: 1, mode: Mode::SeesTarget as u8, ..Reply::default() };
        r.message[..3].copy_from_slice(b"abc");
        r.message_len = 3;
        let c = r.to_command(7, 42);
        assert_eq!((c.header.sender, c.header.tick, c.header.kind), (7, 42, Kind::Command as u32));
        assert_eq!((c.track_rates, c.beacon, c.mode, c.message()), ([1.0, -2.0], 1, 0, &b"abc"[..]));
        // A length past the array is kept, so that the world's check names it.
        r.message_len = 1000;
        assert_eq!(r.to_command(7, 42).message_len, 1000);
        assert_eq!(Reply::default().mode, Mode::Blind as u8);
    }

    #[test]
    fn the_header_declares_every_function_and_field() {
        let h = c_header();
        for (name, _, _) in FUNCTIONS {
            assert!(h.contains(&format!(" {name}(")), "{name}");
        }
        for s in structs() {
            for f in s.fields {
                assert!(h.contains(&format!(" {}", f.name)), "{}.{}", s.name, f.name);
            }
        }
    }
}
