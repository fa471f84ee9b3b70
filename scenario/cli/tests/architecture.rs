//! ARCHITECTURE.md kept honest, the way rust-analyzer's tidy tests keep theirs: the
//! dependency rules it states hold in `cargo metadata`; every file and folder it names
//! exists; every `Type::function` it names is defined; every timer it lists is in
//! `scenario/runtime/src/timers.rs`, and the timers there are the only waits in the
//! runtime and the bus.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

fn architecture() -> String {
    std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap()
}

/// Every `…` span of the text, with the section folder it sits under (from headings
/// such as "### `agents/ocean` — crate …").
fn backticked(text: &str) -> Vec<(Option<String>, String)> {
    let mut out = Vec::new();
    let mut folder = None;
    let mut in_code = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            continue;
        }
        if let Some(h) = line.strip_prefix("### `") {
            folder = h.split('`').next().map(|f| f.trim_end_matches('/').to_string());
        } else if line.starts_with("## ") {
            folder = None;
        }
        for (k, span) in line.split('`').enumerate() {
            if k % 2 == 1 && !span.is_empty() {
                out.push((folder.clone(), span.to_string()));
            }
        }
    }
    out
}

/// Every .rs file of the workspace (not target/), its text.
fn sources() -> BTreeMap<PathBuf, String> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, String>) {
        for e in std::fs::read_dir(dir).unwrap().map_while(Result::ok) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                if !matches!(name.as_str(), "target" | ".git" | "runs" | "node_modules") {
                    walk(&p, out);
                }
            } else if name.ends_with(".rs") {
                out.insert(p.clone(), std::fs::read_to_string(&p).unwrap_or_default());
            }
        }
    }
    let mut out = BTreeMap::new();
    for top in ["agents", "bus", "wire", "scenario", "tests"] {
        walk(&root().join(top), &mut out);
    }
    out
}

#[test]
fn the_dependency_rules_it_states_hold() {
    let out = std::process::Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Normal and build dependencies of each workspace package.
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for p in meta["packages"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap().to_string();
        let set = deps.entry(name).or_default();
        for d in p["dependencies"].as_array().unwrap() {
            if d["kind"].as_str() != Some("dev") {
                set.insert(d["name"].as_str().unwrap().to_string());
            }
        }
    }
    let has = |p: &str, d: &str| deps.get(p).is_some_and(|s| s.contains(d));
    let science = [
        "driftfleet-ocean",
        "driftfleet-estimate",
        "driftfleet-plan",
        "driftfleet-mission",
    ];
    let mut broken = Vec::new();
    for p in science {
        for d in [
            "driftfleet-bus",
            "driftfleet-runtime",
            "zenoh",
            "postcard",
            "tokio",
            "driftfleet-formats",
        ] {
            if has(p, d) {
                broken.push(format!(
                    "{p} depends on {d}: the science knows no transport and no file"
                ));
            }
        }
    }
    for d in ["driftfleet-estimate", "driftfleet-plan", "driftfleet-mission"] {
        if has("driftfleet-ocean", d) {
            broken.push(format!("driftfleet-ocean depends on {d}: dependencies point one way"));
        }
    }
    for (a, b) in [
        ("driftfleet-estimate", "driftfleet-plan"),
        ("driftfleet-plan", "driftfleet-estimate"),
    ] {
        if has(a, b) {
            broken.push(format!("{a} depends on {b}: estimate and plan do not know each other"));
        }
    }
    for d in science.iter().chain(&["driftfleet-formats", "driftfleet-runtime"]) {
        if has("driftfleet-bus", d) {
            broken.push(format!("driftfleet-bus depends on {d}: the bus knows no science"));
        }
    }
    for (p, set) in &deps {
        for d in ["zenoh", "postcard"] {
            if p != "driftfleet-bus" && set.contains(d) {
                broken.push(format!("{p} depends on {d}: only bus knows Zenoh and postcard"));
            }
        }
    }
    // The wire types sit below everything that moves, files or computes them.
    for d in deps.keys().filter(|d| d.starts_with("driftfleet-")) {
        if has("driftfleet-wire", d) {
            broken.push(format!(
                "driftfleet-wire depends on {d}: the wire types know no transport, file or science"
            ));
        }
    }
    for d in ["driftfleet-mission", "driftfleet-runtime", "driftfleet-bus"] {
        if has("driftfleet-formats", d) {
            broken.push(format!(
                "driftfleet-formats depends on {d}: files know the wire types and the science's values, not the agents"
            ));
        }
    }
    for p in deps.keys().filter(|p| p.as_str() != "driftfleet") {
        if has(p, "driftfleet") {
            broken.push(format!("{p} depends on the CLI"));
        }
    }
    // The session is what the CLI and the Python package share: no transport, no figures.
    for d in [
        "driftfleet-bus",
        "driftfleet-runtime",
        "driftfleet-figures",
        "zenoh",
        "tokio",
    ] {
        if has("driftfleet-session", d) {
            broken.push(format!(
                "driftfleet-session depends on {d}: it runs missions in memory and makes rows, for Python too"
            ));
        }
    }
    for (p, set) in &deps {
        for d in ["pyo3", "numpy"] {
            if set.contains(d) {
                broken.push(format!(
                    "{p} depends on {d}: only python/ (outside the workspace) knows Python"
                ));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "ARCHITECTURE.md's rules broken:\n{}",
        broken.join("\n")
    );
}

#[test]
fn every_file_and_folder_it_names_exists() {
    let text = architecture();
    let mut missing = Vec::new();
    for (folder, span) in backticked(&text) {
        let looks_like_path = !span.contains(' ')
            && !span.contains("::")
            && !span.contains('{')
            && !span.contains('*')
            && (span.ends_with(".rs") || span.ends_with(".md") || span.ends_with(".toml") || span.contains('/'))
            && !span.starts_with("driftfleet/")
            && !span.starts_with("…")
            && !span.starts_with("--")
            && !span.contains('=')
            // OUT/state, ROLE.journal: placeholders, not paths.
            && !span
                .split(['/', '.'])
                .any(|part| part.len() >= 2 && part.chars().all(|c| c.is_ascii_uppercase()));
        if !looks_like_path {
            continue;
        }
        let name = span.trim_end_matches('/');
        let candidates: Vec<PathBuf> = {
            let mut c = vec![root().join(name)];
            if let Some(f) = &folder {
                c.push(root().join(f).join(name));
                c.push(root().join(f).join("src").join(name));
                c.push(root().join(f).join("tests").join(name));
                c.push(root().join(f).join("benches").join(name));
            }
            c.push(root().join("docs").join(name));
            c.push(
                root()
                    .join("..")
                    .join("shared")
                    .join(name.trim_start_matches("../shared/")),
            );
            c
        };
        if !candidates.iter().any(|c| c.exists()) {
            missing.push(format!("`{span}` (under {folder:?})"));
        }
    }
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names what does not exist:\n{}",
        missing.join("\n")
    );
}

#[test]
fn every_function_it_names_is_defined() {
    let text = architecture();
    let all: String = sources().into_values().collect::<Vec<_>>().join("\n");
    let mut missing = Vec::new();
    for (_, span) in backticked(&text) {
        // `Type::function` or `module::function` (a lower-case last part).
        let Some((_, f)) = span.rsplit_once("::") else { continue };
        let f = f.trim_end_matches("()");
        if span.contains(' ')
            || f.is_empty()
            || !f
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        {
            continue;
        }
        let defined =
            all.contains(&format!("fn {f}(")) || all.contains(&format!("fn {f}<")) || all.contains(&format!("mod {f}"));
        if !defined {
            missing.push(span);
        }
    }
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names functions that are not defined: {missing:?}"
    );
}

#[test]
fn the_timers_it_lists_are_the_runtimes_only_waits() {
    let text = architecture();
    let timers = std::fs::read_to_string(root().join("scenario/runtime/src/timers.rs")).unwrap();
    let defined: BTreeSet<String> = timers
        .lines()
        .filter_map(|l| l.strip_prefix("pub const ").or_else(|| l.strip_prefix("pub fn ")))
        .map(|l| l.split([':', '(']).next().unwrap().trim().to_string())
        .collect();
    assert!(defined.len() >= 8, "{defined:?}");
    let named: BTreeSet<String> = backticked(&text).into_iter().map(|(_, s)| s).collect();
    let unnamed: Vec<&String> = defined
        .iter()
        .filter(|t| !named.iter().any(|n| n.split('/').any(|part| part == t.as_str())))
        .collect();
    assert!(
        unnamed.is_empty(),
        "timers.rs has timers ARCHITECTURE.md does not name: {unnamed:?}"
    );
    // And nothing else in the runtime or the bus (outside tests) makes a Duration from a
    // literal.
    let mut stray = Vec::new();
    for (path, src) in sources() {
        let rel = path.strip_prefix(root()).unwrap().to_string_lossy().into_owned();
        let in_scope = rel.starts_with("scenario/runtime/src/") || rel.starts_with("bus/src/");
        if !in_scope || rel.ends_with("timers.rs") {
            continue;
        }
        let body = src.split("#[cfg(test)]").next().unwrap_or("");
        for (k, line) in body.lines().enumerate() {
            if line.contains("Duration::from_secs") || line.contains("Duration::from_millis") {
                stray.push(format!("{rel}:{}: {}", k + 1, line.trim()));
            }
        }
    }
    assert!(stray.is_empty(), "waits outside timers.rs:\n{}", stray.join("\n"));
}
