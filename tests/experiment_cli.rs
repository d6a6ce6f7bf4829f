//! `crossway experiment noise-depth` and `crossway plot noise-depth` end to end on a tiny
//! grid (1 iteration of 1 worker per cell): the cells, the summary, a second run that
//! trains nothing, and the figure.

mod cli_common;
use cli_common::{crossway, temp_dir};

#[test]
fn a_tiny_grid_runs_resumes_and_plots() {
    let dir = temp_dir("experiment-noise-depth");
    let d = dir.to_str().unwrap();
    let args = [
        "experiment",
        "noise-depth",
        "--dir",
        d,
        "--noise",
        "1/60,1/6",
        "--depths",
        "2",
        "--seeds",
        "4",
        "--iterations",
        "1",
        "--workers",
        "1",
        "--steps-per-worker",
        "32",
        "--minibatch",
        "16",
        "--tail",
        "1",
        "--jobs",
        "2",
        "--no-progress",
    ];
    let out = crossway(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("4 cells: 0 done, 4 to run"), "{stderr}");
    assert!(
        stderr.contains("ma-ppo-d2-c1_6-s4: final reward"),
        "{stderr}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["cells_done"], 4);
    assert_eq!(summary["groups"][3]["group"], "ma-ppo D=2");
    assert_eq!(summary["groups"][3]["noise_label"], "1/6");
    let policy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cells/ppo-c1_6-s4.json")).unwrap())
            .unwrap();
    assert_eq!(policy["world"]["noise_c1"], 1.0 / 6.0);

    let again = crossway(&args);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert!(stderr.contains("4 cells: 4 done, 0 to run"), "{stderr}");

    let png = dir.join("fig9.png");
    let summary_path = dir.join("summary.json");
    let out = crossway(&[
        "plot",
        "noise-depth",
        summary_path.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    std::fs::remove_dir_all(&dir).ok();
}
