//! Slurm: a run's independent tasks as one array job, and `grainlogic
//! merge` as a job that starts when every task has succeeded
//! (`--dependency=afterok`, cancelled with `--kill-on-invalid-dep` when one
//! fails). Scripts are written into `OUT/slurm/`, submitted with `sbatch`,
//! and the job ids recorded in `OUT/slurm/jobs.json`. Submitting the same
//! run again submits only the tasks whose output is missing or incomplete;
//! the tasks of an evolution or a paper run resume from their checkpoints.

use super::Shard;
use crate::error::Error;
use crate::io;
use crate::search;
use crate::studies::{figures, paper};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// What kind of run the tasks belong to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// `random-search --shard I/N`.
    RandomSearch,
    /// `evolve --replicate R`.
    Evolve,
    /// `paper --task K`.
    Paper,
}

impl Kind {
    /// The command's name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::RandomSearch => "random-search",
            Kind::Evolve => "evolve",
            Kind::Paper => "paper",
        }
    }
}

/// Scheduler options passed through to `sbatch`.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (a task's limit).
    pub time: Option<String>,
    /// At most this many tasks at once (the array's `%` throttle).
    pub array_max: Option<usize>,
    /// `--cpus-per-task` (rayon's threads in each task).
    pub cpus_per_task: usize,
    /// Further `sbatch` arguments, one `#SBATCH` line each.
    pub sbatch_args: Vec<String>,
}

/// A run to be submitted.
#[derive(Debug, Clone)]
pub struct Job {
    /// Its kind.
    pub kind: Kind,
    /// Its output folder (absolute).
    pub out: PathBuf,
    /// Its tasks, numbered from 0.
    pub tasks: usize,
    /// The `grainlogic` program the tasks run (absolute).
    pub program: PathBuf,
    /// The folder the tasks run in (where relative scene paths resolve).
    pub workdir: PathBuf,
    /// A task's arguments; [`TASK`] in an argument stands for its number.
    pub task_args: Vec<String>,
    /// Scheduler options.
    pub options: Options,
}

/// Stands for the task's number in [`Job::task_args`].
pub const TASK: &str = "{task}";

/// The job ids of a submission (`OUT/slurm/jobs.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Jobs {
    /// The array job, if tasks were submitted.
    pub array: Option<String>,
    /// The tasks it runs.
    pub tasks: Vec<usize>,
    /// The merge job.
    pub merge: Option<String>,
}

/// What [`prepare`] found and wrote.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// Tasks already finished.
    pub done: Vec<usize>,
    /// Tasks to submit.
    pub todo: Vec<usize>,
    /// The run is merged already: nothing to submit.
    pub merged: bool,
    /// The array job's script (absent when no task is to run).
    pub array_script: Option<PathBuf>,
    /// The merge job's script.
    pub merge_script: PathBuf,
}

/// Whether task `k` of a run in `out` has finished (its completion mark is
/// there and, for a shard, agrees with its data).
pub fn task_done(kind: Kind, out: &Path, tasks: usize, k: usize) -> bool {
    match kind {
        Kind::RandomSearch => super::read_shard(out, Shard { index: k, count: tasks }, None).is_ok(),
        Kind::Evolve => search::replicate_result(out, k).exists(),
        Kind::Paper => paper::task_done(out, k),
    }
}

/// Whether the run in `out` has been merged (its completion mark is there
/// and agrees with its files).
pub fn merged(kind: Kind, out: &Path) -> bool {
    match kind {
        Kind::RandomSearch => figures::read_random_search(out).is_ok(),
        Kind::Evolve => io::read_json::<search::EvolveSummary>(&out.join("summary.json"))
            .is_ok_and(|s| io::check_manifest(out, &s.files, &out.join("summary.json")).is_ok()),
        Kind::Paper => out.join("results.json").exists(),
    }
}

/// Task numbers as a Slurm array: `0-3,5,7-9`.
pub fn array_spec(tasks: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < tasks.len() {
        let mut j = i;
        while j + 1 < tasks.len() && tasks[j + 1] == tasks[j] + 1 {
            j += 1;
        }
        parts.push(if j > i { format!("{}-{}", tasks[i], tasks[j]) } else { tasks[i].to_string() });
        i = j + 1;
    }
    parts.join(",")
}

/// A word for a POSIX shell, quoted.
fn quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// A task argument for the script: quoted, with [`TASK`] as the array
/// task's number.
fn task_word(s: &str) -> String {
    let part = |p: &str| if p.is_empty() { String::new() } else { quote(p) };
    match s.split_once(TASK) {
        Some((a, b)) => format!("{}\"$SLURM_ARRAY_TASK_ID\"{}", part(a), part(b)),
        None => quote(s),
    }
}

/// A value that goes on an `#SBATCH` line: one line, no shell.
fn sbatch_value(flag: &str, v: &str) -> Result<String, Error> {
    if v.is_empty() || v.chars().any(|c| c.is_control()) {
        return Err(Error::Invalid(format!(
            "{flag} {v:?}: not a value for an #SBATCH line (empty or a control character)"
        )));
    }
    Ok(v.to_string())
}

fn header(job: &Job, name: &str, log: &Path, cpus: usize) -> Result<String, Error> {
    let o = &job.options;
    if job.out.display().to_string().chars().any(char::is_whitespace) {
        return Err(Error::Invalid(format!(
            "--out {:?}: an #SBATCH line cannot hold a path with spaces (the tasks' logs go under it); \
             use another --out",
            job.out.display().to_string()
        )));
    }
    let mut s = String::from("#!/bin/bash\n");
    s += &format!(
        "# grainlogic {}: {} of `grainlogic {} ... --out {}`\n",
        crate::VERSION,
        if name == "merge" { "the merge" } else { "the tasks" },
        job.kind.name(),
        job.out.display()
    );
    s += &format!("#SBATCH --job-name=grainlogic-{}-{name}\n", job.kind.name());
    s += &format!("#SBATCH --cpus-per-task={cpus}\n");
    s += &format!("#SBATCH --output={}\n", sbatch_value("--out", &log.display().to_string())?);
    s += "#SBATCH --open-mode=append\n";
    if let Some(p) = &o.partition {
        s += &format!("#SBATCH --partition={}\n", sbatch_value("--partition", p)?);
    }
    if let Some(t) = &o.time {
        s += &format!("#SBATCH --time={}\n", sbatch_value("--time", t)?);
    }
    for a in &o.sbatch_args {
        s += &format!("#SBATCH {}\n", sbatch_value("--sbatch-arg", a)?);
    }
    Ok(s)
}

/// Find what is done, and write the scripts for the rest into `OUT/slurm/`.
pub fn prepare(job: &Job) -> Result<Prepared, Error> {
    if job.tasks == 0 {
        return Err(Error::Invalid("a run of no tasks: nothing to submit".into()));
    }
    if job.options.cpus_per_task == 0 {
        return Err(Error::Invalid("--cpus-per-task 0: a task needs at least one CPU".into()));
    }
    let (done, todo): (Vec<usize>, Vec<usize>) =
        (0..job.tasks).partition(|&k| task_done(job.kind, &job.out, job.tasks, k));
    let dir = job.out.join("slurm");
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| Error::Io { path: logs.display().to_string(), source: e })?;
    let workdir = quote(&job.workdir.display().to_string());
    let array_script = if todo.is_empty() {
        None
    } else {
        let mut s = header(job, "tasks", &logs.join("task-%a.log"), job.options.cpus_per_task)?;
        let throttle = job.options.array_max.map(|m| format!("%{m}")).unwrap_or_default();
        s += &format!("#SBATCH --array={}{throttle}\n", array_spec(&todo));
        s += "set -eu\n";
        s += "# rayon's threads: the CPUs Slurm gave this task.\n";
        s += "export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n";
        s += &format!("cd {workdir}\n");
        let args: Vec<String> = job.task_args.iter().map(|a| task_word(a)).collect();
        s += &format!("exec {} {}\n", quote(&job.program.display().to_string()), args.join(" "));
        let path = dir.join("tasks.sbatch");
        io::write_atomic(&path, s.as_bytes())?;
        Some(path)
    };
    let mut s = header(job, "merge", &logs.join("merge.log"), 1)?;
    s += "set -eu\n";
    s += &format!("cd {workdir}\n");
    s += &format!(
        "exec {} merge {}\n",
        quote(&job.program.display().to_string()),
        quote(&job.out.display().to_string())
    );
    let merge_script = dir.join("merge.sbatch");
    io::write_atomic(&merge_script, s.as_bytes())?;
    let merged = todo.is_empty() && merged(job.kind, &job.out);
    Ok(Prepared { done, todo, merged, array_script, merge_script })
}

fn run(cmd: &mut Command) -> Result<String, Error> {
    let what = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| {
        Error::Invalid(format!("{what}: cannot run it ({e}); is Slurm installed here (sbatch, squeue)?"))
    })?;
    if !out.status.success() {
        return Err(Error::Invalid(format!("{what}: {}: {}", out.status, String::from_utf8_lossy(&out.stderr).trim())));
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The jobs of `ids` still queued or running.
pub fn queued(ids: &[&str]) -> Result<Vec<String>, Error> {
    if ids.is_empty() {
        return Ok(Vec::new());
    }
    let out = Command::new("squeue")
        .args(["-h", "-o", "%i %T", "--jobs", &ids.join(",")])
        .output()
        .map_err(|e| Error::Invalid(format!("squeue: cannot run it ({e}); is Slurm installed here?")))?;
    // A job Slurm has forgotten makes squeue fail: it is not queued then.
    let err = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() && !err.contains("Invalid job id") {
        return Err(Error::Invalid(format!("squeue --jobs {}: {}: {}", ids.join(","), out.status, err.trim())));
    }
    Ok(String::from_utf8_lossy(&out.stdout).lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect())
}

/// The job id `sbatch --parsable` printed (`ID` or `ID;CLUSTER`).
fn job_id(s: &str) -> Result<String, Error> {
    let id = s.lines().last().unwrap_or("").split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(Error::Invalid(format!("sbatch printed {s:?}, not a job id")));
    }
    Ok(id.to_string())
}

/// Submit what [`prepare`] wrote: the array job, then the merge job after
/// it. Refuses while an earlier submission of the run is still queued.
pub fn submit(job: &Job, p: &Prepared) -> Result<Jobs, Error> {
    ensure_idle(job)?;
    if p.merged {
        return Ok(Jobs::default());
    }
    let array = match &p.array_script {
        Some(script) => Some(job_id(&run(Command::new("sbatch").arg("--parsable").arg(script))?)?),
        None => None,
    };
    let mut merge = Command::new("sbatch");
    merge.arg("--parsable");
    if let Some(a) = &array {
        merge.arg(format!("--dependency=afterok:{a}")).arg("--kill-on-invalid-dep=yes");
    }
    let merge = Some(job_id(&run(merge.arg(&p.merge_script))?)?);
    let jobs = Jobs { array, tasks: p.todo.clone(), merge };
    io::write_json(&job.out.join("slurm").join("jobs.json"), &jobs)?;
    Ok(jobs)
}

/// An error if the run's previous submission (`OUT/slurm/jobs.json`) is
/// still queued or running: call it before [`prepare`] rewrites the scripts.
pub fn ensure_idle(job: &Job) -> Result<(), Error> {
    let path = job.out.join("slurm").join("jobs.json");
    if let Ok(before) = io::read_json::<Jobs>(&path) {
        let ids: Vec<&str> = before.array.iter().chain(before.merge.iter()).map(String::as_str).collect();
        let q = queued(&ids)?;
        if !q.is_empty() {
            return Err(Error::Invalid(format!(
                "{}: the earlier submission is still queued or running ({}); wait for it, or `scancel {}`",
                path.display(),
                q.join(", "),
                ids.join(" ")
            )));
        }
    }
    Ok(())
}

/// How a waited-for submission ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run is merged.
    pub merged: bool,
    /// Tasks that did not finish, each with the end of its log.
    pub failed: Vec<(usize, String)>,
    /// The merge job's state and reason as Slurm last reported them (for
    /// a while after it ends), e.g. `CANCELLED (DependencyNeverSatisfied)`.
    pub merge_state: Option<String>,
    /// Seconds waited.
    pub seconds: f64,
}

/// The last `n` lines of a file ("" if unreadable).
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read(path).map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Wait until the jobs of a submission have left the queue, polling every
/// `poll`, and say how the run ended.
pub fn wait(job: &Job, jobs: &Jobs, poll: Duration) -> Result<Outcome, Error> {
    let t0 = Instant::now();
    let ids: Vec<&str> = jobs.array.iter().chain(jobs.merge.iter()).map(String::as_str).collect();
    while !queued(&ids)?.is_empty() {
        std::thread::sleep(poll);
    }
    let merge_state = jobs.merge.as_deref().and_then(job_state);
    let logs = job.out.join("slurm").join("logs");
    let failed = (0..job.tasks)
        .filter(|&k| !task_done(job.kind, &job.out, job.tasks, k))
        .map(|k| (k, tail(&logs.join(format!("task-{k}.log")), 3)))
        .collect();
    Ok(Outcome { merged: merged(job.kind, &job.out), failed, merge_state, seconds: t0.elapsed().as_secs_f64() })
}

/// A job's state and reason from `scontrol show job` (while Slurm still
/// remembers it).
fn job_state(id: &str) -> Option<String> {
    let out = Command::new("scontrol").args(["show", "job", "-o", id]).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |k: &str| text.split_whitespace().find_map(|w| w.strip_prefix(k)).map(str::to_string);
    let state = field("JobState=")?;
    Some(match field("Reason=").filter(|r| r != "None") {
        Some(r) => format!("{state} ({r})"),
        None => state,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_are_written_as_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[0, 2, 3, 4, 7, 9, 10]), "0,2-4,7,9-10");
        assert_eq!(array_spec(&[5]), "5");
    }

    #[test]
    fn task_words_are_quoted_for_the_shell() {
        assert_eq!(task_word("--scene"), "--scene");
        assert_eq!(task_word("a b'c"), "'a b'\\''c'");
        assert_eq!(task_word("{task}/4"), "\"$SLURM_ARRAY_TASK_ID\"/4");
        assert_eq!(task_word("{task}"), "\"$SLURM_ARRAY_TASK_ID\"");
    }
}
