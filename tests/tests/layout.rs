//! The crate graph keeps the architecture (issue 14): no arrow from a model to a protocol, from
//! a core to the middleware or the command line, or from a library to the plotting stack.
//! Each library is asked of cargo as it builds on its own (`--no-default-features`: without
//! its process binaries).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use system_tests::workspace_root;

/// The crates in the normal dependency tree of `package` built as a library alone.
fn tree(package: &str) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(workspace_root())
        .args(["tree", "--offline", "-p", package, "--no-default-features", "-e", "normal", "--prefix", "none"])
        .output()
        .expect("cargo tree");
    assert!(out.status.success(), "cargo tree -p {package}: {}", String::from_utf8_lossy(&out.stderr));
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect();
    names.sort();
    names.dedup();
    names
}

#[test]
fn each_library_depends_only_on_what_its_job_needs() {
    let middleware = ["iceoryx2", "clap", "runtime", "tracing-subscriber"];
    let forbidden: [(&str, &[&str]); 10] = [
        ("shared-types", &["iceoryx2", "clap", "runtime", "controller", "plant-sim", "csv"]),
        ("controller", &["plant-sim", "aria-protocol", "bridge-serial", "recorder", "plotters", "emulator"]),
        ("plant-sim", &["controller", "aria-protocol", "bridge-serial", "recorder", "plotters", "emulator"]),
        ("aria-protocol", &["shared-types", "plant-sim", "controller", "recorder", "plotters"]),
        ("bridge-serial", &["plant-sim", "controller", "emulator", "recorder", "plotters"]),
        ("emulator", &["controller", "bridge-serial", "recorder", "plotters"]),
        ("lab", &["aria-protocol", "bridge-serial", "emulator", "launchers"]),
        ("recorder", &["plant-sim", "plotters", "aria-protocol", "rustdds", "ros2-client"]),
        ("ros2-msgs", &["iceoryx2", "rustdds", "ros2-client", "controller", "plant-sim", "recorder"]),
        ("launchers", &["controller", "plant-sim", "aria-protocol", "bridge-serial", "emulator", "lab", "plotters"]),
    ];
    let mut wrong = vec![];
    for (package, not) in forbidden {
        let deps = tree(package);
        // the cores and libraries build without the middleware; the launchers are made of it
        let banned = not.iter().chain(if package == "launchers" { &[][..] } else { &middleware[..] });
        for b in banned {
            if deps.iter().any(|d| d == b) {
                wrong.push(format!("{package} depends on {b}"));
            }
        }
    }
    assert!(wrong.is_empty(), "arrows the layout forbids:\n  {}", wrong.join("\n  "));
}

/// Each crate of the whole workspace's tree with the features cargo turns on for it (one set
/// per build of it: a crate built for the host, as a build script's or a proc macro's
/// dependency, is resolved apart), with or without the dev-dependencies.
fn features(with_dev: bool) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(workspace_root()).args(["tree", "--offline", "--workspace", "--prefix", "none", "-f", "{p}|{f}"]);
    if !with_dev {
        cmd.args(["-e", "normal,build"]);
    }
    let out = cmd.output().expect("cargo tree");
    assert!(out.status.success(), "cargo tree --workspace: {}", String::from_utf8_lossy(&out.stderr));
    let mut crates: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for l in String::from_utf8_lossy(&out.stdout).lines() {
        if let Some((p, f)) = l.trim_end_matches("(*)").split_once('|') {
            crates.entry(p.trim().to_string()).or_default().insert(f.trim().to_string());
        }
    }
    crates
}

/// `cargo build` (the binaries, the main job) resolves features without the dev-dependencies,
/// the suite with them: where the two differ for a crate both build, each build compiles it and
/// everything above it again (17 crates, 3.5 min in CI, before `runtime` and `ros2-gateway`
/// asked for the features proptest and criterion turn on). A new dev-dependency that turns on a
/// feature of a shared crate fails here, naming it.
#[test]
fn a_build_and_the_suite_turn_on_the_same_features_of_every_crate_both_build() {
    let build = features(false);
    let suite = features(true);
    let differ: Vec<String> = build
        .iter()
        .filter_map(|(p, f)| suite.get(p).filter(|g| !f.is_subset(g)).map(|g| format!("{p}: build {f:?}, suite {g:?}")))
        .collect();
    assert!(
        differ.is_empty(),
        "features that only the dev-dependencies turn on (ask for them in a normal dependency, as \
         runtime/Cargo.toml does):\n  {}",
        differ.join("\n  ")
    );
}
