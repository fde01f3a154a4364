//! A campaign's journal, for `--resume`: every finished run's row appended to
//! `runs.journal.csv` as its batch ends (the batch's whole lines in one write), so
//! a campaign killed half-way, or a lost shard rerun, picks up the runs it has and
//! runs only the rest. The journal is removed once runs.csv is written.

use super::table::{csv_text, parse_rows, Row};
use super::{atomic_write, Plan};
use anyhow::{bail, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub(super) struct Journal {
    path: PathBuf,
    file: Mutex<File>,
}

/// The rows of a runs.csv-shaped text whose last line may have been cut by a
/// kill (dropped, with everything after the last newline).
fn complete_rows(plan: &Plan, text: &str, path: &Path) -> Result<Vec<Row>> {
    let whole = text.rfind('\n').map_or("", |i| &text[..=i]);
    parse_rows(plan, whole, path)
}

impl Journal {
    /// Opens OUT/runs.journal.csv for `plan`, after writing (or, with `resume`,
    /// checking) OUT/campaign.json. With `resume`, also returns the runs already
    /// done: the journal's and, if the campaign had finished, runs.csv's.
    pub(super) fn open(out: &Path, plan: &Plan, resume: bool) -> Result<(Self, Vec<Row>)> {
        let path = out.join("runs.journal.csv");
        let campaign = out.join("campaign.json");
        let mut done = Vec::new();
        if resume && campaign.exists() {
            let text = std::fs::read_to_string(&campaign)
                .with_context(|| format!("{}: cannot read", campaign.display()))?;
            let theirs: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("{}: not JSON", campaign.display()))?;
            if theirs != plan.to_json() {
                bail!(
                    "{}: another campaign ({theirs}); --resume continues the same scenario, seeds, \
                     --vary and --shard, or use another --out",
                    campaign.display()
                );
            }
            for f in [out.join("runs.csv"), path.clone()] {
                if let Ok(text) = std::fs::read_to_string(&f) {
                    done.extend(complete_rows(plan, &text, &f)?);
                }
            }
            done.sort_by_key(|r| r.index);
            done.dedup_by_key(|r| r.index);
        }
        atomic_write(
            &campaign,
            &(serde_json::to_string_pretty(&plan.to_json())? + "\n"),
        )?;
        // The journal starts again from what is known: whole lines only.
        atomic_write(&path, &csv_text(plan, &done)?)?;
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        Ok((
            Self {
                path,
                file: Mutex::new(file),
            },
            done,
        ))
    }

    /// Appends a finished batch's rows (one write of whole lines).
    pub(super) fn append(&self, plan: &Plan, rows: &[Row]) -> Result<()> {
        let text = csv_text(plan, rows)?;
        let lines = text.split_once('\n').map_or("", |(_, body)| body);
        let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        f.write_all(lines.as_bytes())
            .and_then(|()| f.flush())
            .with_context(|| format!("{}: cannot append", self.path.display()))
    }

    /// The campaign's files are written: the journal is no longer needed.
    pub(super) fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
