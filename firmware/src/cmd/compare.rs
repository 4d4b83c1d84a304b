//! `gazegrasp compare`: two evaluations (`eval --out` directories, `eval
//! --seeds` directories or `trials.csv` files) paired trial by trial — the
//! gained and lost trials per strategy with the sign test, the verdicts, and
//! nbv's gap over random group by group ([`gazegrasp_firmware::compare`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use gazegrasp_firmware::compare::{
    Group, Pairing, compare_by, comparison_md, settings_delta, settings_md,
};
use gazegrasp_firmware::eval::read_trials_csv;

/// Arguments of `gazegrasp compare`.
#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    /// The evaluation before the change: `trials.csv` files or directories
    /// holding one (`eval --out DIR`) or holding sub-directories that do
    /// (`eval --seeds … --out DIR`: its `seed-S/`). Several may be given.
    #[arg(long, num_args = 1.., required = true)]
    pub before: Vec<PathBuf>,
    /// The evaluation after it, given the same way.
    #[arg(long, num_args = 1.., required = true)]
    pub after: Vec<PathBuf>,
    /// Also list every paired trial whose verdict changed.
    #[arg(long)]
    pub list: bool,
    /// Print the comparison as one JSON object instead of Markdown.
    #[arg(long)]
    pub json: bool,
    /// Pair the trials by object, trial, strategy and seed alone, not by α
    /// and β too: the same trials under other settings (`eval --alpha 0.9`
    /// against the reference rows). Each side must hold each trial once.
    #[arg(long)]
    pub across_settings: bool,
}

/// The `trials.csv` files a path stands for, in order: the file itself; a
/// directory's own `trials.csv`; else its sub-directories' (by name, seed
/// numbers in numeric order).
pub fn trials_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    if !path.is_dir() {
        bail!("{}: no such file or directory", path.display());
    }
    let own = path.join("trials.csv");
    if own.is_file() {
        return Ok(vec![own]);
    }
    let mut subs: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("reading {}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("trials.csv").is_file())
        .collect();
    // seed-2 before seed-10.
    subs.sort_by_key(|p| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let digits: String = name.chars().skip_while(|c| !c.is_ascii_digit()).collect();
        (digits.parse::<u64>().unwrap_or(u64::MAX), name)
    });
    if subs.is_empty() {
        bail!(
            "{}: no trials.csv in it or in its sub-directories",
            path.display()
        );
    }
    Ok(subs.into_iter().map(|p| p.join("trials.csv")).collect())
}

/// Reads every `trials.csv` that `paths` stand for, one group each.
pub fn load_groups(paths: &[PathBuf]) -> Result<Vec<Group>> {
    let mut out = Vec::new();
    for p in paths {
        for f in trials_files(p)? {
            let text =
                std::fs::read_to_string(&f).with_context(|| format!("reading {}", f.display()))?;
            let records = read_trials_csv(&text).with_context(|| format!("{}", f.display()))?;
            let label = f
                .parent()
                .and_then(|d| d.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| f.display().to_string());
            out.push(Group { label, records });
        }
    }
    Ok(out)
}

/// Whether `dir` is one of the sub-directories `eval` writes under the
/// directory holding the run's `settings.json`: a base seed's (`seed-S/`,
/// beside `seeds.json`) or an α/β setting's (beside the run's own
/// `trials.csv`).
fn in_an_eval_run(dir: &Path) -> bool {
    let seed_dir = dir
        .file_name()
        .and_then(|n| n.to_str())
        .and_then(|n| n.strip_prefix("seed-"))
        .is_some_and(|s| s.parse::<u64>().is_ok());
    let Some(up) = dir.parent() else {
        return false;
    };
    seed_dir || up.join("seeds.json").is_file() || up.join("trials.csv").is_file()
}

/// The `settings.json` files that `paths` stand for: each `trials.csv`'s
/// own directory's, or else, for a directory `eval` writes under a run's
/// (`seed-S/`, an α/β setting's), the run's; each file once, parsed.
pub fn load_settings(paths: &[PathBuf]) -> Result<Vec<serde_json::Value>> {
    let mut seen: Vec<PathBuf> = Vec::new();
    let mut out = Vec::new();
    for p in paths {
        for f in trials_files(p)? {
            let Some(dir) = f.parent() else { continue };
            let above = dir.parent().filter(|_| in_an_eval_run(dir));
            let found = [Some(dir), above]
                .into_iter()
                .flatten()
                .map(|d| d.join("settings.json"))
                .find(|s| s.is_file());
            let Some(file) = found else { continue };
            let canonical = file.canonicalize().unwrap_or_else(|_| file.clone());
            if seen.contains(&canonical) {
                continue;
            }
            seen.push(canonical);
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a settings file", file.display()))?;
            if !v.is_object() {
                bail!(
                    "{}: not a settings file (not a JSON object)",
                    file.display()
                );
            }
            out.push(v);
        }
    }
    Ok(out)
}

/// Runs `gazegrasp compare`.
pub fn run(a: &CompareArgs) -> Result<()> {
    let before = load_groups(&a.before).context("the before side")?;
    let after = load_groups(&a.after).context("the after side")?;
    let by = if a.across_settings {
        Pairing::Trial
    } else {
        Pairing::Settings
    };
    let c = compare_by(&before, &after, by)?;
    let settings = settings_delta(
        &load_settings(&a.before).context("the before side")?,
        &load_settings(&a.after).context("the after side")?,
    );
    if a.json {
        let mut v = serde_json::to_value(&c)?;
        if let Some(m) = v.as_object_mut() {
            m.insert("settings".into(), serde_json::to_value(&settings)?);
        }
        outln!("{}", serde_json::to_string(&v)?);
    } else {
        outln!(
            "{}\n\n{}",
            comparison_md(&c, a.list).trim_end(),
            settings_md(&settings).trim_end()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("gazegrasp-compare-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const CSV: &str = "object,trial,strategy,seed,alpha,beta,budget_phase1,budget_phase2,views_phase1,views_phase2,grasp_views,p_collision,rejections,success,verdict,reason,sim_s\n\
        mug1,0,nbv,SEED,0.1,0.01,,,2,2,2,0.000000,0,1,success,lifts,10.00\n";

    #[test]
    fn seed_directories_are_read_in_numeric_order_and_bad_paths_refused() {
        let d = scratch("order");
        for s in [10, 2, 1] {
            let sub = d.join(format!("seed-{s}"));
            std::fs::create_dir_all(&sub).unwrap();
            std::fs::write(sub.join("trials.csv"), CSV.replace("SEED", &s.to_string())).unwrap();
        }
        std::fs::create_dir_all(d.join("not-a-run")).unwrap();
        let files = trials_files(&d).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|f| {
                f.parent()
                    .unwrap()
                    .file_name()
                    .unwrap()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        assert_eq!(names, ["seed-1", "seed-2", "seed-10"]);
        let groups = load_groups(std::slice::from_ref(&d)).unwrap();
        assert_eq!(groups.len(), 3);
        assert_eq!(groups[2].records[0].spec.seed, 10);
        // A directory of its own trials.csv is that file alone.
        assert_eq!(trials_files(&d.join("seed-2")).unwrap().len(), 1);
        assert!(trials_files(&d.join("not-a-run")).is_err());
        assert!(trials_files(&d.join("missing")).is_err());
        // A malformed file is named in the error.
        std::fs::write(d.join("seed-2/trials.csv"), "object,trial\nmug1,0\n").unwrap();
        let e = format!("{:#}", load_groups(std::slice::from_ref(&d)).unwrap_err());
        assert!(e.contains("seed-2") && e.contains("line 1"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn across_settings_pairs_a_calibration_run_with_the_reference() {
        let d = scratch("across");
        let (before, after) = (d.join("before.csv"), d.join("after.csv"));
        std::fs::write(&before, CSV.replace("SEED", "7")).unwrap();
        std::fs::write(
            &after,
            CSV.replace("SEED", "7").replace(",0.1,0.01,", ",0.9,0.01,"),
        )
        .unwrap();
        let args = |across_settings| CompareArgs {
            before: vec![before.clone()],
            after: vec![after.clone()],
            list: false,
            json: true,
            across_settings,
        };
        assert!(run(&args(false)).is_err(), "α differs: nothing pairs");
        assert!(run(&args(true)).is_ok());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn settings_are_found_beside_or_above_each_trials_file_and_read_once() {
        let d = scratch("settings");
        for s in [1, 2] {
            let sub = d.join(format!("seed-{s}"));
            std::fs::create_dir_all(&sub).unwrap();
            std::fs::write(sub.join("trials.csv"), CSV.replace("SEED", &s.to_string())).unwrap();
        }
        // No settings file anywhere: nothing, and no error.
        assert!(load_settings(std::slice::from_ref(&d)).unwrap().is_empty());
        // One above the seeds serves them all, once.
        std::fs::write(d.join("settings.json"), r#"{"shadows": false}"#).unwrap();
        let all =
            load_settings(&[d.clone(), d.join("seed-2"), d.join("seed-1/trials.csv")]).unwrap();
        assert_eq!(all.len(), 1);
        // A seed's own file comes before the one above it.
        std::fs::write(d.join("seed-2/settings.json"), r#"{"shadows": true}"#).unwrap();
        let two = load_settings(&[d.join("seed-2")]).unwrap();
        assert_eq!(two, [serde_json::json!({"shadows": true})]);
        assert_eq!(load_settings(std::slice::from_ref(&d)).unwrap().len(), 2);
        // Not above a directory eval did not write there.
        let stray = d.join("notes");
        std::fs::create_dir_all(&stray).unwrap();
        std::fs::write(stray.join("trials.csv"), CSV.replace("SEED", "3")).unwrap();
        assert!(
            load_settings(std::slice::from_ref(&stray))
                .unwrap()
                .is_empty()
        );
        // Beside an eval run's own trials.csv (an α/β setting's), it is.
        std::fs::write(d.join("trials.csv"), CSV.replace("SEED", "1")).unwrap();
        assert_eq!(
            load_settings(std::slice::from_ref(&stray)).unwrap().len(),
            1
        );
        std::fs::remove_file(d.join("trials.csv")).unwrap();
        // A malformed one is named.
        std::fs::write(d.join("settings.json"), "[1, 2]").unwrap();
        let e = format!("{:#}", load_settings(&[d.join("seed-1")]).unwrap_err());
        assert!(
            e.contains("settings.json") && e.contains("not a settings file"),
            "{e}"
        );
        std::fs::write(d.join("settings.json"), "{").unwrap();
        assert!(load_settings(&[d.join("seed-1")]).is_err());
        let _ = std::fs::remove_dir_all(&d);
    }
}
