//! Reading and merging the sweep files of `crossway traffic --json` for `crossway plot traffic`,
//! so one throughput-delay figure can carry the baselines' sweep and a policy's sweep without
//! re-running either.

use anyhow::{bail, Context};
use crossway::eval::traffic::TrafficFigures;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The part of a sweep file the figure needs.
#[derive(Debug, Deserialize)]
struct SweepFile {
    seed: u64,
    warmup_s: f64,
    window_s: f64,
    noise_c1: f64,
    runs: Vec<TrafficFigures>,
}

/// Reads one sweep file, saying which file is wrong when it is.
fn read_sweep(path: &Path) -> anyhow::Result<SweepFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not a sweep file written by `crossway traffic --json`",
            path.display()
        )
    })
}

/// The runs of every file, and the controllers to draw: `wanted` in its order, or every
/// controller in file order. A controller's flows may come from several files (a sweep
/// carried on to higher flows in a second run); a flow present in several files is taken
/// from the first.
/// Refuses files of different seed, warm-up, window or noise (their curves would not compare)
/// and a wanted controller no file has.
pub fn merge_sweeps(
    paths: &[PathBuf],
    wanted: &[String],
) -> anyhow::Result<(Vec<TrafficFigures>, Vec<String>)> {
    let mut figures: Vec<TrafficFigures> = Vec::new();
    let mut names: Vec<String> = Vec::new();
    let mut first: Option<(PathBuf, u64, f64, f64, f64)> = None;
    for path in paths {
        let sweep = read_sweep(path)?;
        let key = (sweep.seed, sweep.warmup_s, sweep.window_s, sweep.noise_c1);
        match &first {
            None => first = Some((path.clone(), key.0, key.1, key.2, key.3)),
            Some((p0, s, w, win, c)) if (*s, *w, *win, *c) != key => bail!(
                "{} (seed {}, warm-up {} s, window {} s, c1 {}) and {} (seed {s}, warm-up {w} s, \
                 window {win} s, c1 {c}) are not the same sweep settings: their curves would not \
                 compare; re-run one with the other's settings",
                path.display(),
                key.0,
                key.1,
                key.2,
                key.3,
                p0.display()
            ),
            Some(_) => {}
        }
        for run in sweep.runs {
            let taken = figures
                .iter()
                .any(|f| f.controller == run.controller && f.flow_vph == run.flow_vph);
            if taken {
                continue;
            }
            if !names.contains(&run.controller) {
                names.push(run.controller.clone());
            }
            figures.push(run);
        }
    }
    if wanted.is_empty() {
        return Ok((figures, names));
    }
    if let Some(missing) = wanted.iter().find(|w| !names.contains(w)) {
        bail!(
            "no sweep file has controller {missing:?}; they have: {}",
            names.join(", ")
        );
    }
    Ok((figures, wanted.to_vec()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, seed: u64, controllers: &[&str]) -> PathBuf {
        let base = std::fs::read_to_string("docs/traffic/sweep.json").expect("baseline sweep");
        let mut doc: serde_json::Value = serde_json::from_str(&base).expect("json");
        doc["seed"] = serde_json::json!(seed);
        let runs = doc["runs"].as_array().expect("runs").clone();
        let kept: Vec<_> = runs
            .into_iter()
            .filter(|r| controllers.contains(&r["controller"].as_str().unwrap_or("")))
            .collect();
        doc["runs"] = serde_json::Value::Array(kept);
        let path = dir.join(name);
        std::fs::write(&path, doc.to_string()).expect("write");
        path
    }

    #[test]
    fn merges_files_of_one_sweep_and_refuses_different_settings_or_absent_controllers() {
        let dir = std::env::temp_dir().join(format!("crossway-plot-sweeps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let a = write(&dir, "a.json", 1, &["fcfs", "vics"]);
        let b = write(&dir, "b.json", 1, &["vics", "overpass"]);
        let (figs, names) = merge_sweeps(&[a.clone(), b.clone()], &[]).expect("merge");
        assert_eq!(names, ["fcfs", "vics", "overpass"]);
        let vics_runs = figs.iter().filter(|f| f.controller == "vics").count();
        let (in_a, _) = merge_sweeps(std::slice::from_ref(&a), &["vics".into()]).expect("a");
        let vics_in_a = in_a.iter().filter(|f| f.controller == "vics").count();
        assert!(vics_in_a > 0);
        assert_eq!(vics_runs, vics_in_a, "vics taken once, from the first file");
        // A file carrying vics on to other flows adds those flows.
        let c = write(&dir, "c.json", 1, &["vics"]);
        let mut doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&c).expect("read")).expect("json");
        for r in doc["runs"].as_array_mut().expect("runs") {
            r["flow_vph"] = serde_json::json!(r["flow_vph"].as_f64().expect("flow") + 10_000.0);
        }
        std::fs::write(&c, doc.to_string()).expect("write");
        let (carried, _) = merge_sweeps(&[a.clone(), c], &["vics".into()]).expect("carried on");
        let vics_carried = carried.iter().filter(|f| f.controller == "vics").count();
        assert_eq!(
            vics_carried,
            2 * vics_in_a,
            "the other file's flows are added"
        );
        let (_, picked) =
            merge_sweeps(&[a.clone(), b.clone()], &["overpass".into()]).expect("pick");
        assert_eq!(picked, ["overpass"]);
        let err = merge_sweeps(&[a.clone(), b], &["signal".into()]).expect_err("absent");
        assert!(err.to_string().contains("signal"), "{err}");
        let c = write(&dir, "c.json", 7, &["stop"]);
        let err = merge_sweeps(&[a, c], &[]).expect_err("different seeds");
        assert!(
            err.to_string().contains("not the same sweep settings"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
