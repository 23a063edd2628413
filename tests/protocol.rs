//! The wire protocol as documented: `ipc/include/mrv_protocol.h` and the layout tables of
//! `docs/protocol.md` are checked against the Rust messages of `ipc/src/msg.rs`, field by
//! field. The C header is compiled with `_Static_assert` on every size and offset (needs `cc`;
//! outside CI a missing compiler is a skip with a message).

use std::mem::{offset_of, size_of};
use std::path::Path;

use ipc::{Command, Header, Hypothesis, Kind, Mode, NeighbourObs, SensorSample};

/// `(C struct, Rust struct, field, offset)` of every field, and the size of every struct (also
/// the reference for the Python kit, `tests/python.rs`): from the layout records of
/// `ipc::layout`, whose offsets are the compiler's (`offset_of!`), so a field added to
/// `ipc/src/msg.rs` is checked here without a change to this file.
/// `SensorSample` → `mrv_sensor_sample`: a Rust struct's name in C.
fn c_name(rust: &str) -> String {
    let mut out = String::from("mrv");
    for ch in rust.chars() {
        if ch.is_ascii_uppercase() {
            out.push('_');
        }
        out.push(ch.to_ascii_lowercase());
    }
    out
}

/// Every field `(struct.field, C type, doc, offset)` and every struct `(name, doc, size)`.
pub(crate) type Layouts = (Vec<(String, &'static str, &'static str, usize)>, Vec<(String, &'static str, usize)>);

pub(crate) fn layout() -> Layouts {
    let mut fields = Vec::new();
    let mut sizes = Vec::new();
    for s in ipc::layout::structs() {
        sizes.push((c_name(s.name), s.name, s.size));
        for f in s.fields {
            fields.push((c_name(s.name), s.name, f.name, f.offset));
        }
    }
    // The records against the types themselves, for the fields the kit's loop relies on.
    assert_eq!(sizes.iter().find(|s| s.1 == "SensorSample").map(|s| s.2), Some(size_of::<SensorSample>()));
    assert_eq!(sizes.iter().find(|s| s.1 == "Command").map(|s| s.2), Some(size_of::<Command>()));
    let off = |t: &str, f: &str| fields.iter().find(|x| x.1 == t && x.2 == f).map(|x| x.3);
    assert_eq!(off("SensorSample", "wake_after"), Some(offset_of!(SensorSample, wake_after)));
    assert_eq!(off("SensorSample", "neighbours"), Some(offset_of!(SensorSample, neighbours)));
    assert_eq!(off("Command", "hypotheses"), Some(offset_of!(Command, hypotheses)));
    assert_eq!(off("Command", "message"), Some(offset_of!(Command, message)));
    assert_eq!(off("Command", "values"), Some(offset_of!(Command, values)));
    assert_eq!(sizes.iter().find(|s| s.1 == "Declaration").map(|s| s.2), Some(size_of::<Command>()));
    assert_eq!(
        sizes.len(),
        10,
        "Header, NeighbourObs, SensorSample, Hypothesis, Command, ValueName, ModeName, Declaration, Message, Inbox"
    );
    let _ = (size_of::<Header>(), size_of::<Hypothesis>(), size_of::<NeighbourObs>());
    (fields, sizes)
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_c_header_has_the_rust_layout() {
    let Ok(cc) = which_cc() else {
        assert!(std::env::var("CI").is_err(), "CI must have a C compiler (cc) for the header test");
        eprintln!("skipped: no C compiler (cc), the header test needs one");
        return;
    };
    let (fields, sizes) = layout();
    let mut c = String::from("#include <stddef.h>\n#include \"mrv_protocol.h\"\n");
    for (s, _, n) in &sizes {
        c += &format!("_Static_assert(sizeof(struct {s}) == {n}, \"size of {s}\");\n");
    }
    for (s, _, f, off) in &fields {
        c += &format!("_Static_assert(offsetof(struct {s}, {f}) == {off}, \"offset of {s}.{f}\");\n");
    }
    let consts: [(&str, u64); 31] = [
        ("MRV_PROTOCOL_VERSION", u64::from(ipc::PROTOCOL_VERSION)),
        ("MRV_WIRE_HYPOTHESES", ipc::WIRE_HYPOTHESES as u64),
        ("MRV_WORLD_ID", u64::from(ipc::WORLD_ID)),
        ("MRV_NO_WAKE", u64::from(ipc::NO_WAKE)),
        ("MRV_MAX_NEIGHBOURS", ipc::MAX_NEIGHBOURS as u64),
        ("MRV_MAX_MESSAGE_BYTES", ipc::MAX_MESSAGE_BYTES as u64),
        ("MRV_KIND_SENSORS", Kind::Sensors as u64),
        ("MRV_KIND_STOP", Kind::Stop as u64),
        ("MRV_KIND_ORDER", Kind::Order as u64),
        ("MRV_KIND_COMMAND", Kind::Command as u64),
        ("MRV_KIND_HELLO", Kind::Hello as u64),
        ("MRV_KIND_GONE", Kind::Gone as u64),
        ("MRV_KIND_DECLARE", Kind::Declare as u64),
        ("MRV_HEADER_DECLARES", u64::from(ipc::header_flags::DECLARES)),
        ("MRV_MAX_VALUES", ipc::MAX_VALUES as u64),
        ("MRV_FIRST_DECLARED_MODE", u64::from(ipc::FIRST_DECLARED_MODE)),
        ("MRV_SENSOR_ODOMETRY", u64::from(ipc::sensor_flags::ODOMETRY)),
        ("MRV_SENSOR_FIX", u64::from(ipc::sensor_flags::FIX)),
        ("MRV_SENSOR_FIX_POSITION", u64::from(ipc::sensor_flags::FIX_POSITION)),
        ("MRV_SENSOR_FIX_RANGE", u64::from(ipc::sensor_flags::FIX_RANGE)),
        ("MRV_SENSOR_TARGET_IN_RANGE", u64::from(ipc::sensor_flags::TARGET_IN_RANGE)),
        ("MRV_SENSOR_TRUTH", u64::from(ipc::sensor_flags::TRUTH)),
        ("MRV_MODE_SEES_TARGET", Mode::SeesTarget as u64),
        ("MRV_MODE_FOLLOWS_BEACON", Mode::FollowsBeacon as u64),
        ("MRV_MODE_BLIND", Mode::Blind as u64),
        ("MRV_MODE_PRESCRIBED", Mode::Prescribed as u64),
        ("MRV_MODE_STOPPED", Mode::Stopped as u64),
        ("MRV_MODE_FROZEN", Mode::Frozen as u64),
        ("MRV_MODE_PARKED", Mode::Parked as u64),
        ("MRV_MODE_SEARCHING", Mode::Searching as u64),
        (
            "sizeof(((struct mrv_sensor_sample *)0)->neighbours) / sizeof(struct mrv_neighbour_obs)",
            ipc::MAX_NEIGHBOURS as u64,
        ),
    ];
    for (name, v) in consts {
        c += &format!(
            "_Static_assert((unsigned long long)({name}) == {v}ull, \"value of {}\");\n",
            name.replace('"', "")
        );
    }
    let d = tempfile::tempdir().expect("tmp");
    let file = d.path().join("layout.c");
    std::fs::write(&file, c).expect("write layout.c");
    // -Wpadded: the C compiler may add no padding of its own; every pad is a named field.
    let o = std::process::Command::new(cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Wpadded", "-Werror", "-fsyntax-only", "-I"])
        .arg(repo().join("ipc/include"))
        .arg(&file)
        .output()
        .expect("run cc");
    assert!(
        o.status.success(),
        "ipc/include/mrv_protocol.h differs from ipc/src/msg.rs:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `ipc/include/mrv_controller.h` has the layout of `ipc/src/controller.rs` (every size and
/// offset asserted, no padding of the compiler's own), and it and the C++ wrapper
/// `mrv_controller.hpp` compile without a warning (C11 and C++17).
#[test]
fn the_controller_headers_have_the_rust_abi_and_compile() {
    let Ok(cc) = which_cc() else {
        assert!(std::env::var("CI").is_err(), "CI must have a C compiler (cc) for the header test");
        eprintln!("skipped: no C compiler (cc), the header test needs one");
        return;
    };
    let mut c = String::from("#include <stddef.h>\n#include \"mrv_controller.h\"\n");
    for s in ipc::controller::structs() {
        let name = c_name(s.name);
        c += &format!("_Static_assert(sizeof(struct {name}) == {}, \"size of {name}\");\n", s.size);
        for f in s.fields {
            c += &format!(
                "_Static_assert(offsetof(struct {name}, {}) == {}, \"offset of {name}.{}\");\n",
                f.name, f.offset, f.name
            );
        }
    }
    c += &format!(
        "_Static_assert(MRV_CONTROLLER_ABI_VERSION == {}u, \"ABI version\");\nMRV_CONTROLLER_ABI()\n",
        ipc::controller::CONTROLLER_ABI_VERSION
    );
    let d = tempfile::tempdir().expect("tmp");
    let file = d.path().join("abi.c");
    std::fs::write(&file, c).expect("write abi.c");
    let o = std::process::Command::new(cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Wpadded", "-Werror", "-fsyntax-only", "-I"])
        .arg(repo().join("ipc/include"))
        .arg(&file)
        .output()
        .expect("run cc");
    assert!(
        o.status.success(),
        "ipc/include/mrv_controller.h differs from ipc/src/controller.rs:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let cpp = d.path().join("wrapper.cpp");
    std::fs::write(&cpp, "#include \"mrv_controller.hpp\"\nstruct Still : mrv::Controller { mrv::Reply step(const mrv::Sample&) override { return {}; } };\nMRV_REGISTER_CONTROLLER(Still)\n").unwrap();
    let o = std::process::Command::new("c++")
        .args(["-std=c++17", "-Wall", "-Wextra", "-Werror", "-fsyntax-only", "-I"])
        .arg(repo().join("ipc/include"))
        .arg(&cpp)
        .output();
    match o {
        Ok(o) => assert!(o.status.success(), "ipc/include/mrv_controller.hpp:\n{}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => assert!(std::env::var("CI").is_err(), "CI must have c++ for the wrapper test: {e}"),
    }
}

fn which_cc() -> Result<&'static str, ()> {
    for cc in ["cc", "gcc", "clang"] {
        if std::process::Command::new(cc).arg("--version").output().is_ok_and(|o| o.status.success()) {
            return Ok(cc);
        }
    }
    Err(())
}

/// The layout tables of `docs/protocol.md`: one `### \`Rust\` / \`struct c\`` section per
/// message, rows `| offset | \`field\` | …`. Every field is there, at its offset, and no other.
#[test]
fn the_protocol_document_has_the_rust_layout() {
    let text = std::fs::read_to_string(repo().join("docs/protocol.md")).expect("docs/protocol.md");
    let (fields, sizes) = layout();
    let mut documented: Vec<(String, String, usize)> = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        if let Some(h) = line.strip_prefix("### `") {
            current = h.split('`').next().filter(|n| sizes.iter().any(|(_, r, _)| r == n)).map(String::from);
            if let Some(n) = &current {
                let (_, _, size) = sizes.iter().find(|(_, r, _)| r == n).expect("size");
                assert!(
                    line.contains(&format!("{size} bytes")) || line.contains(&format!("{} bytes", thousands(*size))),
                    "{line}: wrong size, {n} is {size} bytes"
                );
            }
            continue;
        }
        if line.starts_with('#') {
            // Another section (the barrier page's words have offsets too).
            current = None;
            continue;
        }
        let Some(n) = &current else { continue };
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() > 3
            && let Ok(off) = cells[1].parse::<usize>()
        {
            documented.push((n.clone(), cells[2].trim_matches('`').to_string(), off));
        }
    }
    let want: Vec<(String, String, usize)> =
        fields.iter().map(|(_, r, f, o)| (r.to_string(), f.to_string(), *o)).collect();
    for w in &want {
        assert!(documented.contains(w), "docs/protocol.md: {}.{} at offset {} is missing or wrong", w.0, w.1, w.2);
    }
    for d in &documented {
        assert!(want.contains(d), "docs/protocol.md: {}.{} at offset {} is not in ipc/src/msg.rs", d.0, d.1, d.2);
    }
}

fn thousands(n: usize) -> String {
    if n < 1000 { n.to_string() } else { format!("{},{:03}", n / 1000, n % 1000) }
}

/// The C header and the Python layout are generated from `ipc/src/msg.rs`, the controller ABI's
/// header from `ipc/src/controller.rs` (`swarm protocol --emit c|python|controller`): the
/// checked-in copies are exactly that output.
#[test]
fn the_checked_in_layouts_are_generated_from_the_rust_messages() {
    for (file, emit, generated) in [
        ("ipc/include/mrv_protocol.h", "c", ipc::layout::c_header()),
        ("python/mrv_agent/layout.py", "python", ipc::layout::python_layout()),
        ("ipc/include/mrv_controller.h", "controller", ipc::controller::c_header()),
    ] {
        let on_disk = std::fs::read_to_string(repo().join(file)).unwrap_or_default();
        assert!(
            on_disk == generated,
            "{file} is not what ipc/src/msg.rs generates; regenerate it: \
             target/release/swarm protocol --emit {emit} > {file}"
        );
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_swarm"))
            .args(["protocol", "--emit", emit])
            .output()
            .unwrap();
        assert!(o.status.success() && o.stdout == generated.as_bytes(), "swarm protocol --emit {emit} prints the same");
    }
}
