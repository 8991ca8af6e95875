//! The host build's job log against the Program: `job <i> <kind>` lines from
//! network.c, and runtime-c's own line for every transfer, wait, NE16 wait
//! and barrier, in order (docs/codegen.md "The job log").

use gapc_program::{job_line, EntityRef, Job, Program};

/// The lines a run of the first `jobs` jobs of `p` must log: (job lines,
/// runtime lines).
pub fn expected(p: &Program, jobs: usize) -> (Vec<String>, Vec<String>) {
    let mut job_lines = Vec::new();
    let mut runtime = Vec::new();
    for (id, j) in p.jobs.iter().take(jobs) {
        let line = job_line(p, j);
        let kind = line.split(' ').next().unwrap_or("").to_string();
        job_lines.push(format!("job {} {kind}", id.index()));
        match j {
            // "dma cldma t0 in b0:L2@0x360 -> ..." -> "dma cldma in L2@0x360 -> ..."
            Job::Dma(_) => runtime.push(
                line.split(' ')
                    .filter(|w| !(w.starts_with('t') && w[1..].parse::<u32>().is_ok()))
                    .map(|w| match w.split_once(':') {
                        Some((b, rest)) if b.starts_with('b') => rest,
                        _ => w,
                    })
                    .collect::<Vec<_>>()
                    .join(" "),
            ),
            Job::DmaWait { .. } => {
                runtime.push(line.rsplit_once(' ').map(|x| x.0).unwrap_or("").to_string())
            }
            Job::Ne16Wait { .. } | Job::Barrier => runtime.push(line),
            Job::Kernel(_) => {}
        }
    }
    (job_lines, runtime)
}

/// Checks `log` against the first `jobs` jobs of `p`; the first difference
/// on failure.
pub fn check(p: &Program, log: &str, jobs: usize) -> Result<(), String> {
    let (want_jobs, want_rt) = expected(p, jobs);
    let got_jobs: Vec<&str> = log.lines().filter(|l| l.starts_with("job ")).collect();
    first_difference("job", &want_jobs, &got_jobs)?;
    // Runtime lines without the host transfer numbers (" #k"), which the Program does not have.
    let got_rt: Vec<String> = log
        .lines()
        .filter(|l| {
            ["dma ", "wait ", "ne16-wait ", "barrier"]
                .iter()
                .any(|k| l.starts_with(k))
        })
        .map(|l| {
            l.split(' ')
                .filter(|w| !w.starts_with('#'))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    let got_rt: Vec<&str> = got_rt.iter().map(String::as_str).collect();
    first_difference("runtime", &want_rt, &got_rt)
}

fn first_difference(what: &str, want: &[String], got: &[&str]) -> Result<(), String> {
    for (i, w) in want.iter().enumerate() {
        match got.get(i) {
            Some(g) if *g == w => {}
            Some(g) => return Err(format!("{what} line {i}: expected '{w}', logged '{g}'")),
            None => {
                return Err(format!(
                    "{what} log ends after {i} lines; expected '{w}' next"
                ))
            }
        }
    }
    if got.len() > want.len() {
        return Err(format!(
            "{what} log has {} extra lines, first '{}'",
            got.len() - want.len(),
            got[want.len()]
        ));
    }
    Ok(())
}
