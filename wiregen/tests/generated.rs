//! The generated bindings agree with the Rust types: the committed files are what the Rust
//! types give today, the C compiler lays the header's structs out as Rust does (its static
//! asserts), and ctypes lays the Python module's structures out as Rust does (asked through a
//! real python3), with the same code values.

use std::path::Path;
use std::process::Command;

use osif_wiregen::layout::{Kind, Layout, Scalar, layouts};
use osif_wiregen::tables::tables;
use osif_wiregen::{C_HEADER_PATH, PYTHON_PATH, generate, repo_root, stale};

#[test]
fn the_committed_python_module_and_c_header_match_the_rust_types() {
    let files = generate().unwrap();
    let stale: Vec<_> = stale(&repo_root(), &files).iter().map(|g| g.path).collect();
    assert!(
        stale.is_empty(),
        "{stale:?} differ from what the Rust types of osif-msgs give: run `cargo run -p osif-wiregen` and commit the result"
    );
}

#[test]
fn the_layouts_are_the_pinned_wire_layouts() {
    let all = layouts().unwrap();
    let sizes: Vec<_> = all.iter().map(|l| (l.name, l.type_name, l.size)).collect();
    assert_eq!(
        sizes,
        [
            ("StateV3", "osif::StateV3", 688),
            ("SetpointV1", "osif::SetpointV1", 40),
            ("TaskParamsV2", "osif::TaskParamsV2", 88),
            ("MoveParamsV1", "osif::MoveParamsV1", 136),
            ("PayloadV1", "osif::PayloadV1", 32),
            ("CommandV2", "osif::CommandV2", 288),
            ("ReplyV1", "osif::ReplyV1", 56),
        ]
    );
    let state = &all[0];
    let q = state.fields.iter().find(|f| f.name == "q").unwrap();
    assert_eq!(
        (q.offset, q.size, q.kind),
        (24, 56, Kind::Array(Scalar::F64, 7))
    );
    let params = all[5].fields.iter().find(|f| f.name == "params").unwrap();
    assert_eq!(
        (params.offset, params.kind),
        (24, Kind::Struct("TaskParamsV2"))
    );
}

#[test]
fn a_field_list_that_misses_a_field_is_refused_naming_it() {
    let mut state: Layout = layouts().unwrap().remove(0);
    // As if a field had been added to the Rust type but not to the list.
    state.fields.remove(3);
    let e = state.check().unwrap_err().to_string();
    assert!(
        e.contains("StateV3") && e.contains("field `dq` starts at byte 80"),
        "{e}"
    );
    assert!(e.contains("wiregen/src/layout.rs"), "{e}");
    let mut state: Layout = layouts().unwrap().remove(0);
    state.fields.pop();
    let e = state.check().unwrap_err().to_string();
    assert!(e.contains("cover 686 of its 688 bytes"), "{e}");
}

fn have(tool: &str) -> bool {
    Command::new(tool).arg("--version").output().is_ok()
}

fn compile(compiler: &str, std: &str, ext: &str) {
    let dir = std::env::temp_dir().join(format!("osif-wiregen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join(format!("use_header.{ext}"));
    std::fs::write(
        &src,
        "#include \"osif.h\"\nint main(void) { osif_StateV3 s; s.seq = OSIF_WIRE_VERSION; return (int)(s.seq - 3u); }\n",
    )
    .unwrap();
    let include = repo_root().join(Path::new(C_HEADER_PATH).parent().unwrap());
    let out = Command::new(compiler)
        .args([
            std,
            "-Wall",
            "-Wextra",
            "-pedantic",
            "-Werror",
            "-fsyntax-only",
            "-I",
        ])
        .arg(&include)
        .arg(&src)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{compiler} {std} rejects {C_HEADER_PATH} (a static assert on a size or offset failed?):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_c_header_compiles_as_c11_and_cpp11_with_every_layout_assert() {
    for (compiler, std, ext) in [("gcc", "-std=c11", "c"), ("g++", "-std=c++11", "cpp")] {
        if !have(compiler) {
            eprintln!(
                "SKIPPED: {compiler} is not installed; the header's static asserts were not compiled"
            );
            continue;
        }
        compile(compiler, std, ext);
    }
}

/// Prints, per payload, ctypes' own size and field offsets, and per table the enum members.
const PROBE: &str = r#"
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("osif_wire", sys.argv[1])
m = importlib.util.module_from_spec(spec)
spec.loader.exec_module(m)
import ctypes
out = {"layouts": {}, "codes": {}, "type_names": {}}
for cls in m.PAYLOADS:
    out["layouts"][cls.__name__] = [ctypes.sizeof(cls), ctypes.alignment(cls)] + [
        [name, getattr(cls, name).offset, getattr(cls, name).size] for name, _ in cls._fields_]
    out["type_names"][cls.__name__] = cls.type_name()
for name in sys.argv[2:]:
    out["codes"][name] = sorted([int(c), c.kebab] for c in getattr(m, name))
print(json.dumps(out))
"#;

#[test]
fn ctypes_lays_out_the_python_module_as_rust_does_with_the_same_codes() {
    if !have("python3") {
        eprintln!("SKIPPED: python3 is not installed; the ctypes layout was not checked");
        return;
    }
    let tables = tables();
    let out = Command::new("python3")
        .args(["-c", PROBE])
        .arg(repo_root().join(PYTHON_PATH))
        .args(tables.iter().map(|t| t.name))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python3 could not import {PYTHON_PATH}:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for l in layouts().unwrap() {
        let mut want = vec![serde_json::json!(l.size), serde_json::json!(l.align)];
        want.extend(
            l.fields
                .iter()
                .map(|f| serde_json::json!([f.name, f.offset, f.size])),
        );
        assert_eq!(
            got["layouts"][l.name],
            serde_json::Value::Array(want),
            "{}",
            l.name
        );
        assert_eq!(got["type_names"][l.name], l.type_name);
    }
    for t in &tables {
        let mut want: Vec<_> = t
            .codes
            .iter()
            .map(|c| serde_json::json!([c.value, c.kebab]))
            .collect();
        want.sort_by_key(|v| v[0].as_u64());
        assert_eq!(
            got["codes"][t.name],
            serde_json::Value::Array(want),
            "{}",
            t.name
        );
    }
}
