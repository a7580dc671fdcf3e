//! The workspace's layering, checked against ARCHITECTURE.md: each crate's direct
//! dependencies are exactly the ones its row of the crate table allows, and the core and
//! study crates have no rendering or GUI crate anywhere in their dependency trees.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

/// The host's target triple (`rustc -vV`'s `host:` line), so that `cargo metadata` resolves
/// only the packages this platform builds (and needs nothing it has not downloaded).
fn host_triple() -> String {
    let out = Command::new("rustc")
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("rustc -vV names the host")
        .to_string()
}

/// The workspace's metadata, as `cargo metadata` gives it for this platform (resolved:
/// features unified), read once for all the tests here.
fn metadata() -> &'static Value {
    static META: OnceLock<Value> = OnceLock::new();
    META.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let out = Command::new(cargo)
            .args([
                "metadata",
                "--format-version",
                "1",
                "--offline",
                "--filter-platform",
            ])
            .arg(host_triple())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("cargo metadata runs");
        assert!(
            out.status.success(),
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
    })
}

/// The crate table of ARCHITECTURE.md: crate name → the crates it may depend on (the
/// backticked names of its "may depend on" column).
fn allowed() -> BTreeMap<String, BTreeSet<String>> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("ARCHITECTURE.md"))
            .expect("ARCHITECTURE.md");
    let mut table = BTreeMap::new();
    let rows = text
        .lines()
        .skip_while(|l| !l.starts_with("| crate |"))
        .take_while(|l| l.starts_with('|'));
    for line in rows {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // | `crate` | what it does | may depend on |
        if cells.len() != 5 || !cells[1].starts_with('`') {
            continue;
        }
        let name = cells[1].trim_matches('`').to_string();
        let deps = cells[3]
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect();
        table.insert(name, deps);
    }
    table
}

/// Direct dependencies of the workspace's packages (normal ones: not dev, not build).
fn direct(meta: &Value) -> BTreeMap<String, BTreeSet<String>> {
    let members: BTreeSet<&str> = meta["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| members.contains(p["id"].as_str().unwrap()))
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .collect();
            (p["name"].as_str().unwrap().to_string(), deps)
        })
        .collect()
}

/// Every package name in `root`'s tree of normal dependencies (itself excluded).
fn closure(meta: &Value, root: &str) -> BTreeSet<String> {
    let packages = meta["packages"].as_array().unwrap();
    let name_of: BTreeMap<&str, &str> = packages
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let nodes: BTreeMap<&str, &Value> = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| (n["id"].as_str().unwrap(), n))
        .collect();
    let start = packages
        .iter()
        .find(|p| p["name"] == root && p["source"].is_null())
        .unwrap_or_else(|| panic!("no workspace package {root}"))["id"]
        .as_str()
        .unwrap();
    let mut seen = BTreeSet::new();
    let mut todo = vec![start];
    while let Some(id) = todo.pop() {
        for dep in nodes[id]["deps"].as_array().unwrap() {
            let normal = dep["dep_kinds"]
                .as_array()
                .unwrap()
                .iter()
                .any(|k| k["kind"].is_null());
            let dep_id = dep["pkg"].as_str().unwrap();
            if normal && seen.insert(dep_id) {
                todo.push(dep_id);
            }
        }
    }
    seen.iter().map(|id| name_of[id].to_string()).collect()
}

#[test]
fn every_crate_depends_on_exactly_what_architecture_md_allows() {
    let meta = metadata();
    let table = allowed();
    let actual = direct(meta);
    assert_eq!(
        table.keys().collect::<Vec<_>>(),
        actual.keys().collect::<Vec<_>>(),
        "ARCHITECTURE.md's crate table must have one row per workspace crate"
    );
    for (name, deps) in &actual {
        let allowed = &table[name];
        let extra: Vec<_> = deps.difference(allowed).collect();
        let unused: Vec<_> = allowed.difference(deps).collect();
        assert!(
            extra.is_empty() && unused.is_empty(),
            "{name}: depends on {extra:?}, which ARCHITECTURE.md does not allow; \
             ARCHITECTURE.md lists {unused:?}, which it does not depend on"
        );
    }
}

#[test]
fn core_and_study_never_see_rendering_or_gui_crates() {
    let meta = metadata();
    let graphics = [
        "wgpu",
        "winit",
        "egui",
        "eframe",
        "egui-wgpu",
        "egui_plot",
        "epaint",
    ];
    let forbidden: [(&str, Vec<&str>); 3] = [
        (
            "squat-core",
            [
                &graphics[..],
                &["plotters", "image", "squat-render", "squat-study"],
            ]
            .concat(),
        ),
        ("squat-study", [&graphics[..], &["squat-render"]].concat()),
        // winit is in the renderer's tree only because the workspace unifies features: the
        // application's eframe turns on egui-wgpu's `winit` feature.
        ("squat-render", vec!["eframe", "squat-study"]),
    ];
    for (krate, names) in forbidden {
        let tree = closure(meta, krate);
        let found: Vec<_> = names.iter().filter(|f| tree.contains(**f)).collect();
        assert!(
            found.is_empty(),
            "{krate}'s dependency tree holds {found:?}"
        );
    }
    // The check can fail: the application's tree does hold them.
    let app = closure(meta, "squat");
    assert!(app.contains("wgpu") && app.contains("eframe") && app.contains("squat-core"));
}
