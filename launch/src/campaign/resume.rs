//! Resuming an interrupted campaign (`ascent campaign <file> --resume`): the results already
//! in the run folder's `results.jsonl` are kept, and only the cases without one are flown.
//!
//! A result is kept only if it can be mixed with new ones: the run folder must hold the same
//! campaign file, the results must have been made by the same build of `ascent` (the
//! executable's fingerprint in `build.json`: a changed planner gives other results for the
//! same case), and each record's seed and drawn values must be its case's.

use super::draw::Case;
use super::report::ResultRecord;
use anyhow::{bail, Context};
use std::collections::BTreeMap;
use std::path::Path;

/// The file in the run folder that names the build the results were made by.
pub const BUILD_FILE: &str = "build.json";

/// Size and 64-bit FNV-1a hash of the running executable.
pub fn build_fingerprint() -> anyhow::Result<serde_json::Value> {
    let exe = std::env::current_exe().context("cannot locate the ascent executable")?;
    let bytes = std::fs::read(&exe).with_context(|| format!("cannot read {}", exe.display()))?;
    // FNV-1a: a stable hash (std's hasher may change between Rust releases).
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    Ok(serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "exe_bytes": bytes.len(),
        "exe_fnv1a": format!("{hash:016x}"),
    }))
}

/// What `--resume` keeps of a run folder's results.
#[derive(Debug, Default)]
pub struct Previous {
    /// Results of this run's cases, by case id.
    pub results: BTreeMap<u64, ResultRecord>,
    /// Lines of cases beyond this run's `--cases`: written back unchanged, not reported.
    pub other_lines: Vec<String>,
}

/// The results of `run_dir` that `--resume` keeps. Errors name the file (and line) that
/// stops the resume.
pub fn previous_results(
    run_dir: &Path,
    campaign_text: &str,
    cases: &[Case],
) -> anyhow::Result<Previous> {
    let toml_path = run_dir.join("campaign.toml");
    let old = std::fs::read_to_string(&toml_path).with_context(|| {
        format!(
            "--resume: cannot read {} (no campaign was started in this run folder)",
            toml_path.display()
        )
    })?;
    if old != campaign_text {
        bail!(
            "--resume: {} differs from the campaign file: the run folder holds another campaign",
            toml_path.display()
        );
    }
    let build_path = run_dir.join(BUILD_FILE);
    let old_build: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&build_path)
            .with_context(|| format!("--resume: cannot read {}", build_path.display()))?,
    )
    .with_context(|| format!("--resume: {} is not valid JSON", build_path.display()))?;
    let build = build_fingerprint()?;
    if old_build != build {
        bail!(
            "--resume: the results in {} were made by another build of ascent ({old_build}; this one is {build}): their cases would fly differently now — start a new run folder",
            run_dir.display()
        );
    }
    let path = run_dir.join("results.jsonl");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let by_id: BTreeMap<u64, &Case> = cases.iter().map(|c| (c.id, c)).collect();
    let mut kept = Previous::default();
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    for (i, line) in lines.iter().enumerate() {
        let at = format!("{}:{}", path.display(), i + 1);
        if !line.ends_with('\n') {
            // The last line of a run killed while writing it: that case is flown again.
            tracing::warn!("{at}: an incomplete last line is dropped; its case is flown again");
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let r: ResultRecord =
            serde_json::from_str(line).with_context(|| format!("{at}: not a case result"))?;
        let Some(case) = by_id.get(&r.case_id) else {
            // A case beyond this run's --cases (the first N cases are the same for any N).
            kept.other_lines.push(line.trim_end().to_string());
            continue;
        };
        if r.seed != case.seed || r.drawn != case.drawn {
            bail!(
                "{at}: case {} was drawn differently (seed {} and its draws, against {} now)",
                r.case_id,
                r.seed,
                case.seed
            );
        }
        if kept.results.insert(r.case_id, r).is_some() {
            bail!("{at}: a second result for case {}", case.id);
        }
    }
    Ok(kept)
}
