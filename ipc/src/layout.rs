//! The wire layout as data, from the message definitions themselves: every message struct and
//! enum of [`crate::msg`] is declared through [`wire_struct!`] or [`wire_enum!`], which define
//! the Rust type and record its fields (name, type, offset, doc) or variants beside it. The C
//! header (`ipc/include/mrv_protocol.h`) and the Python layout (`python/mrv_agent/layout.py`)
//! are generated from these records ([`c_header`], [`python_layout`]; `swarm protocol --emit
//! c|python`), and a test fails when a checked-in copy differs, so a change to the layout is
//! made once, in `msg.rs`.

use std::fmt::Write as _;

/// The element type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elem {
    U8,
    U32,
    U64,
    F64,
    /// Another wire struct, by its Rust name.
    Struct(&'static str),
    /// `const char*`, a NUL-terminated string (the controller ABI only: never in shared memory).
    CStr,
    /// `const T*` to wire structs, by the Rust name of `T` (the controller ABI only).
    Ptr(&'static str),
}

/// A type that can be a field of a wire struct.
pub trait WireType {
    const ELEM: Elem;
    /// 0 for a single value, N for `[T; N]`.
    const LEN: usize;
}

macro_rules! scalar {
    ($t:ty, $e:ident) => {
        impl WireType for $t {
            const ELEM: Elem = Elem::$e;
            const LEN: usize = 0;
        }
    };
}
scalar!(u8, U8);
scalar!(u32, U32);
scalar!(u64, U64);
scalar!(f64, F64);

impl WireType for *const std::ffi::c_char {
    const ELEM: Elem = Elem::CStr;
    const LEN: usize = 0;
}

impl<T: WireStruct> WireType for *const T {
    const ELEM: Elem = Elem::Ptr(T::NAME);
    const LEN: usize = 0;
}

impl<T: WireType, const N: usize> WireType for [T; N] {
    const ELEM: Elem = T::ELEM;
    const LEN: usize = N;
}

/// One field of a wire struct.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub elem: Elem,
    pub len: usize,
    pub offset: usize,
    /// The field's doc comment, a line each.
    pub doc: &'static [&'static str],
}

/// A `#[repr(C)]` message struct and its fields.
pub trait WireStruct {
    const NAME: &'static str;
    const DOC: &'static str;
    const SIZE: usize;
    const FIELDS: &'static [Field];
}

/// One bit of a wire flags field.
#[derive(Debug, Clone, Copy)]
pub struct Flag {
    pub name: &'static str,
    pub value: u32,
    pub doc: &'static [&'static str],
}

/// One variant of a wire enum.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub value: u32,
    pub doc: &'static [&'static str],
}

/// Declares a `#[repr(C)]` message struct and records its layout ([`WireStruct`]). Fields may
/// carry doc comments only.
macro_rules! wire_struct {
    (
        doc = $sdoc:literal;
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[doc = $doc:literal])* pub $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        #[doc = $sdoc]
        #[repr(C)]
        $(#[$meta])*
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: $ty ),*
        }

        impl $crate::layout::WireType for $name {
            const ELEM: $crate::layout::Elem = $crate::layout::Elem::Struct(stringify!($name));
            const LEN: usize = 0;
        }

        impl $crate::layout::WireStruct for $name {
            const NAME: &'static str = stringify!($name);
            const DOC: &'static str = $sdoc;
            const SIZE: usize = ::core::mem::size_of::<$name>();
            const FIELDS: &'static [$crate::layout::Field] = &[$(
                $crate::layout::Field {
                    name: stringify!($field),
                    elem: <$ty as $crate::layout::WireType>::ELEM,
                    len: <$ty as $crate::layout::WireType>::LEN,
                    offset: ::core::mem::offset_of!($name, $field),
                    doc: &[$($doc),*],
                }
            ),*];
        }
    };
}

/// Declares a fieldless wire enum with explicit values, its `from_*` decoder, and its
/// [`Variant`]s (`Kind::VARIANTS`).
macro_rules! wire_enum {
    (
        doc = $sdoc:literal;
        $(#[$meta:meta])*
        pub enum $name:ident : $repr:ident, $from:ident {
            $( $(#[doc = $doc:literal])* $variant:ident = $value:literal ),* $(,)?
        }
    ) => {
        #[doc = $sdoc]
        #[repr($repr)]
        $(#[$meta])*
        pub enum $name {
            $( $(#[doc = $doc])* $variant = $value ),*
        }

        impl $name {
            /// Every variant, in order, for the generated layouts.
            pub const VARIANTS: &'static [$crate::layout::Variant] = &[$(
                $crate::layout::Variant { name: stringify!($variant), value: $value, doc: &[$($doc),*] }
            ),*];
            /// The doc comment of the type.
            pub const DOC: &'static str = $sdoc;

            pub fn $from(v: $repr) -> Option<Self> {
                match v {
                    $( $value => Some(Self::$variant), )*
                    _ => None,
                }
            }
        }
    };
}

/// Declares a module of `u32` flag constants and their [`Flag`]s (`ALL`).
macro_rules! wire_flags {
    (
        $(#[doc = $mdoc:literal])*
        pub mod $module:ident {
            $( $(#[doc = $doc:literal])* pub const $name:ident: u32 = $value:expr; )*
        }
    ) => {
        $(#[doc = $mdoc])*
        pub mod $module {
            $( $(#[doc = $doc])* pub const $name: u32 = $value; )*

            /// Every flag with its doc, for the generated layouts.
            pub const ALL: &[$crate::layout::Flag] =
                &[$( $crate::layout::Flag { name: stringify!($name), value: $name, doc: &[$($doc),*] } ),*];
        }
    };
}

pub(crate) use {wire_enum, wire_flags, wire_struct};

/// A named constant of the protocol.
struct Constant {
    /// The name in C (after `MRV_`) and in Python.
    name: String,
    value: u64,
    doc: String,
}

fn constants() -> Vec<Constant> {
    let c = |name: &str, value: u64, doc: &str| Constant { name: name.to_string(), value, doc: doc.to_string() };
    let mut out = vec![
        c(
            "PROTOCOL_VERSION",
            u64::from(crate::PROTOCOL_VERSION),
            "The protocol version of this layout: Header.protocol and the spec's \"protocol\".",
        ),
        c("WORLD_ID", u64::from(crate::WORLD_ID), "Header.sender of the world."),
        c("NO_WAKE", u64::from(crate::NO_WAKE), "SensorSample.wake_after when the world polls and needs no wake-up."),
        c(
            "MAX_NEIGHBOURS",
            crate::MAX_NEIGHBOURS as u64,
            "Neighbour observations in a sample (the valid ones are at the front).",
        ),
        c(
            "MAX_MESSAGE_BYTES",
            crate::MAX_MESSAGE_BYTES as u64,
            "Payload bytes a Command's message and an Inbox entry hold (comms.message_bytes is at most this).",
        ),
        c("WIRE_HYPOTHESES", crate::WIRE_HYPOTHESES as u64, "Hypotheses a command carries (estimator.kind = gsf)."),
        c("MAX_VALUES", crate::MAX_VALUES as u64, "Named values an agent may declare (Command.values)."),
        c("VALUE_NAME_BYTES", crate::VALUE_NAME_BYTES as u64, "Bytes of a declared value's name (NUL-padded)."),
        c("UNIT_BYTES", crate::UNIT_BYTES as u64, "Bytes of a declared value's unit (NUL-padded)."),
        c("MAX_DECLARED_MODES", crate::MAX_DECLARED_MODES as u64, "Modes of its own an agent may declare."),
        c("MODE_NAME_BYTES", crate::MODE_NAME_BYTES as u64, "Bytes of a declared mode's name (NUL-padded)."),
        c(
            "FIRST_DECLARED_MODE",
            u64::from(crate::FIRST_DECLARED_MODE),
            "Command.mode of an agent's first declared mode; the k-th is this plus k.",
        ),
    ];
    // The sensor flags with their own docs (declared through `wire_flags!`).
    out.extend(crate::msg::sensor_flags::ALL.iter().map(|f| Constant {
        name: format!("SENSOR_{}", f.name),
        value: u64::from(f.value),
        doc: format!("SensorSample.flags: {}", plain(f.doc)),
    }));
    out.extend(crate::msg::header_flags::ALL.iter().map(|f| Constant {
        name: format!("HEADER_{}", f.name),
        value: u64::from(f.value),
        doc: format!("Header.flags: {}", plain(f.doc)),
    }));
    out
}

/// A struct of the protocol: its name, doc, size and fields.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub name: &'static str,
    pub doc: &'static str,
    pub size: usize,
    pub fields: &'static [Field],
}

pub(crate) fn layout<T: WireStruct>() -> Layout {
    Layout { name: T::NAME, doc: T::DOC, size: T::SIZE, fields: T::FIELDS }
}

/// Every wire struct, each after the structs it contains.
pub fn structs() -> Vec<Layout> {
    use crate::msg::*;
    vec![
        layout::<Header>(),
        layout::<NeighbourObs>(),
        layout::<SensorSample>(),
        layout::<Hypothesis>(),
        layout::<Command>(),
        layout::<ValueName>(),
        layout::<ModeName>(),
        layout::<Declaration>(),
        layout::<Message>(),
        layout::<Inbox>(),
    ]
}

fn enums() -> Vec<(&'static str, &'static str, &'static [Variant])> {
    use crate::msg::*;
    vec![
        ("Kind", Kind::DOC, Kind::VARIANTS),
        ("Mode", Mode::DOC, Mode::VARIANTS),
        ("Order", Order::DOC, Order::VARIANTS),
        ("Held", Held::DOC, Held::VARIANTS),
        ("Exit", crate::exit::Exit::DOC, crate::exit::Exit::VARIANTS),
    ]
}

/// `SensorSample` → `sensor_sample`.
pub(crate) fn snake(name: &str) -> String {
    let mut out = String::new();
    for (i, ch) in name.chars().enumerate() {
        if ch.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(ch.to_ascii_lowercase());
    }
    out
}

/// A doc comment as one line of plain text: the lines joined, Rust's link brackets dropped.
pub(crate) fn plain(lines: &[&str]) -> String {
    let text = lines.iter().map(|l| l.trim()).collect::<Vec<_>>().join(" ");
    text.replace("[`", "`").replace("`]", "`").replace("*/", "* /")
}

pub(crate) fn bytes(n: usize) -> String {
    let s = n.to_string();
    if n < 1000 { s } else { format!("{},{}", &s[..s.len() - 3], &s[s.len() - 3..]) }
}

const GENERATED: &str = "generated by `swarm protocol --emit";

/// The C header of the protocol (`ipc/include/mrv_protocol.h`).
pub fn c_header() -> String {
    let mut h = String::new();
    let _ = writeln!(
        h,
        "/*\n * mrv-swarm wire protocol: the messages of ipc/src/msg.rs as C structs ({GENERATED} c`;\n \
         * do not edit: change msg.rs and regenerate, a test compares this file with the output).\n \
         *\n * Little endian, explicit padding; tests/protocol.rs compiles this header with _Static_assert\n \
         * on every size and offset. See docs/protocol.md for the services, the handshake and the rules.\n */"
    );
    h += "#ifndef MRV_PROTOCOL_H\n#define MRV_PROTOCOL_H\n\n#include <stdint.h>\n\n#ifdef __cplusplus\nextern \"C\" {\n#endif\n";
    for c in constants() {
        let value = match c.name.as_str() {
            "WORLD_ID" => "UINT32_MAX".to_string(),
            "NO_WAKE" => "(UINT32_MAX - 1u)".to_string(),
            n if n.starts_with("SENSOR_") => format!("(1u << {})", c.value.trailing_zeros()),
            _ => format!("{}u", c.value),
        };
        let _ = write!(h, "\n/* {} */\n#define MRV_{} {value}\n", c.doc, c.name);
    }
    let modes: Vec<String> = crate::Mode::agent_values().iter().map(u8::to_string).collect();
    let _ = write!(
        h,
        "\n/* Mode values an agent may send (the world alone sets the others). */\n#define MRV_AGENT_MODES {{ {} }}\n",
        modes.join(", ")
    );
    for (name, doc, variants) in enums() {
        let _ = write!(h, "\n/* {} */\nenum mrv_{} {{\n", plain(&[doc]), snake(name));
        for (i, v) in variants.iter().enumerate() {
            let comma = if i + 1 < variants.len() { "," } else { "" };
            let _ = writeln!(
                h,
                "    MRV_{}_{} = {}{comma} /* {} */",
                name.to_uppercase(),
                snake(v.name).to_uppercase(),
                v.value,
                plain(v.doc)
            );
        }
        h += "};\n";
    }
    for s in structs() {
        let _ = write!(h, "\n/* {} {} bytes. */\nstruct mrv_{} {{\n", plain(&[s.doc]), bytes(s.size), snake(s.name));
        c_struct_body(&mut h, s.fields);
    }
    h += "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* MRV_PROTOCOL_H */\n";
    h
}

/// The C type of a field's element.
fn c_type(e: Elem) -> String {
    match e {
        Elem::U8 => "uint8_t".to_string(),
        Elem::U32 => "uint32_t".to_string(),
        Elem::U64 => "uint64_t".to_string(),
        Elem::F64 => "double".to_string(),
        Elem::Struct(n) => format!("struct mrv_{}", snake(n)),
        Elem::CStr => "const char*".to_string(),
        Elem::Ptr(n) => format!("const struct mrv_{}*", snake(n)),
    }
}

/// A struct's fields in C, one a line with its doc, and the closing brace.
pub(crate) fn c_struct_body(h: &mut String, fields: &[Field]) {
    for f in fields {
        let len = if f.len > 0 { format!("[{}]", f.len) } else { String::new() };
        let doc = plain(f.doc);
        let comment = if doc.is_empty() { String::new() } else { format!(" /* {doc} */") };
        let _ = writeln!(h, "    {} {}{len};{comment}", c_type(f.elem), f.name);
    }
    *h += "};\n";
}

/// The Python layout of the protocol (`python/mrv_agent/layout.py`): constants, enums, ctypes
/// structures, and for each struct its field offsets.
pub fn python_layout() -> String {
    let mut p = String::new();
    let _ = write!(
        p,
        "\"\"\"The wire protocol's layout: constants, enums and ctypes structures ({GENERATED} python`).\n\n\
         Do not edit: change ipc/src/msg.rs and regenerate; a test compares this file with the output.\n\
         ``protocol`` adds helpers to these classes.\n\"\"\"\n\nimport ctypes\n"
    );
    for c in constants() {
        let value = if c.value > 0xFFFF { format!("0x{:X}", c.value) } else { c.value.to_string() };
        let _ = write!(p, "\n#: {}\n{} = {value}\n", c.doc, c.name.strip_prefix("SENSOR_").unwrap_or(&c.name));
    }
    for (name, doc, variants) in enums() {
        let _ = write!(p, "\n\nclass {name}:\n    \"\"\"{}\"\"\"\n\n", plain(&[doc]).replace('`', "``"));
        for v in variants {
            let _ = writeln!(
                p,
                "    #: {}\n    {} = {}",
                plain(v.doc).replace('`', "``"),
                snake(v.name).to_uppercase(),
                v.value
            );
        }
    }
    let modes: Vec<String> = crate::Mode::agent_values().iter().map(u8::to_string).collect();
    let _ = write!(
        p,
        "\n\n#: ``Mode`` values an agent may send (the world alone sets the others).\nAGENT_MODES = ({})\n",
        modes.join(", ")
    );
    for s in structs() {
        let _ = write!(
            p,
            "\n\nclass {}(ctypes.Structure):\n    \"\"\"{} {} bytes.\"\"\"\n\n    _fields_ = [\n",
            s.name,
            plain(&[s.doc]).replace('`', "``"),
            bytes(s.size)
        );
        for f in s.fields {
            let ty = match f.elem {
                Elem::U8 => "ctypes.c_uint8".to_string(),
                Elem::U32 => "ctypes.c_uint32".to_string(),
                Elem::U64 => "ctypes.c_uint64".to_string(),
                Elem::F64 => "ctypes.c_double".to_string(),
                Elem::Struct(n) => n.to_string(),
                Elem::CStr | Elem::Ptr(_) => "ctypes.c_void_p".to_string(),
            };
            let ty = if f.len > 0 { format!("{ty} * {}", f.len) } else { ty };
            let _ = writeln!(p, "        (\"{}\", {ty}),", f.name);
        }
        let _ =
            write!(p, "    ]\n\n    @staticmethod\n    def type_name() -> str:\n        return \"mrv::{}\"\n", s.name);
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The recorded offsets are C's layout rules applied to the recorded fields: nothing
    /// is missing between two fields and nothing after the last but the struct's padding.
    #[test]
    fn every_byte_of_every_struct_is_a_recorded_field() {
        let size_of = |e: Elem| match e {
            Elem::U8 => 1,
            Elem::U32 => 4,
            Elem::U64 | Elem::F64 => 8,
            Elem::CStr | Elem::Ptr(_) => size_of::<usize>(),
            Elem::Struct(n) => structs().iter().find(|s| s.name == n).expect("a recorded struct").size,
        };
        for s in structs().into_iter().chain(crate::controller::structs()) {
            let mut end = 0;
            for f in s.fields {
                assert_eq!(f.offset, end, "{}.{}: a gap the layout does not record", s.name, f.name);
                end = f.offset + size_of(f.elem) * f.len.max(1);
            }
            assert_eq!(end, s.size, "{}: trailing bytes the layout does not record", s.name);
        }
    }

    #[test]
    fn the_generated_files_name_every_field() {
        let (c, py) = (c_header(), python_layout());
        for s in structs() {
            for f in s.fields {
                assert!(c.contains(&format!(" {}", f.name)), "C: {}.{}", s.name, f.name);
                assert!(py.contains(&format!("(\"{}\",", f.name)), "Python: {}.{}", s.name, f.name);
            }
        }
    }
}
