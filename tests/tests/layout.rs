//! The crate graph keeps the architecture (issue 14): no arrow from a model to a protocol, from
//! a core to the middleware or the command line, or from a library to the plotting stack.
//! Each library is asked of cargo as it builds on its own (`--no-default-features`: without
//! its process binaries).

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
