//! The `experiment` binary: outputs as promised, bad input rejected with a clear message.

use std::process::Command;

use system_tests::{bin, scenario_path, TempDir};

#[test]
fn writes_csv_summary_and_plots() {
    let out = TempDir::new("experiment-cli");
    let st = Command::new(bin("experiment"))
        .arg(scenario_path("paper-eight-load"))
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("loaded") && stdout.contains("summary.json"), "{stdout}");

    for run in ["unloaded", "loaded"] {
        let csv = std::fs::read_to_string(out.path().join(format!("{run}.csv"))).unwrap();
        let mut lines = csv.lines();
        assert_eq!(
            lines.next().unwrap(),
            "t,x_d,y_d,x,y,psi,u,w,u_ref,w_ref,dist_error,theta_hat_1,theta_hat_2,theta_hat_3,theta_hat_4,theta_hat_5,theta_hat_6,u_meas,w_meas"
        );
        assert_eq!(lines.count(), 3001, "one row per 0.1 s over 300 s, both ends included");
        for png in ["path", "theta"] {
            let bytes = std::fs::read(out.path().join(format!("{run}_{png}.png"))).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        }
    }
    assert!(out.path().join("distance_error.png").exists());

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "paper-eight-load");
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for key in [
        "name",
        "controller",
        "adaptation",
        "duration_s",
        "iae",
        "ise",
        "itae",
        "itse",
        "energy",
        "mean_dist_error_m",
        "max_dist_error_m",
        "windows",
        "theta_hat_final",
        "theta_hat_drift",
        "wall_time_s",
    ] {
        assert!(!runs[0][key].is_null(), "summary key {key} missing: {}", runs[0]);
    }
    assert_eq!(runs[0]["controller"], "later");
    assert_eq!(runs[0]["adaptation"], "sigma");
    assert_eq!(runs[0]["theta_hat_final"].as_array().unwrap().len(), 6);
    assert_eq!(runs[0]["windows"][1]["from_s"], 250.0);
}

#[test]
fn bad_scenario_gives_one_clear_line_and_a_failure_code() {
    let dir = TempDir::new("experiment-bad");
    let file = dir.path().join("bad.toml");
    std::fs::write(
        &file,
        "name = \"bad\"\nduration_s = 10.0\n[plant.theta]\nvalues = [-0.26, 0.25, 0.0, 1.0, 0.0, 1.0]\n",
    )
    .unwrap();
    let st = Command::new(bin("experiment")).arg(&file).arg("--out").arg(dir.path()).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("plant.theta.values[0]") && err.contains("-0.26"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let csv_scenario = dir.path().join("csv.toml");
    std::fs::write(dir.path().join("ref.csv"), "t,x,y\n0,0,0\n1,1,oops\n").unwrap();
    std::fs::write(&csv_scenario, "name = \"c\"\nduration_s = 1.0\n[trajectory]\nkind = \"csv\"\npath = \"ref.csv\"\n")
        .unwrap();
    let st = Command::new(bin("experiment")).arg(&csv_scenario).arg("--out").arg(dir.path()).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("ref.csv:3") && err.contains("oops"), "{err}");
}

/// A PNG's width and height (its IHDR).
fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn the_robustness_benchmark_plots_one_panel_per_robot_and_one_row_per_robot() {
    let out = TempDir::new("experiment-robustness");
    let st =
        Command::new(bin("experiment")).arg(scenario_path("robustness")).arg("--out").arg(out.path()).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    // eleven robots: small multiples of three columns by four rows, the laws in each panel
    assert_eq!(png_size(&out.path().join("distance_error.png")), (3 * 520, 4 * 340 + 50));
    // one row per robot, its name at the left
    assert_eq!(png_size(&out.path().join("laws.png")), (1000, 140 + 55 * 11));
    // a scenario of plain runs keeps one chart
    let out2 = TempDir::new("experiment-plain");
    let st = Command::new(bin("experiment"))
        .arg(scenario_path("paper-eight-load"))
        .arg("--out")
        .arg(out2.path())
        .output()
        .unwrap();
    assert!(st.status.success());
    assert_eq!(png_size(&out2.path().join("distance_error.png")), (1100, 600));
    assert!(!out2.path().join("laws.png").exists());
}
