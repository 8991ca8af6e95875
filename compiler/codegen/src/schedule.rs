//! Schedule compression: the emitters' per-job render data folded into
//! loops, so a layer's tiles become one `for` statement instead of one
//! statement per job (docs/codegen.md "Loops").
//!
//! Each job's render data (a serde value) is split into a *shape*, everything
//! that must be identical between iterations (kinds, kernel entries, shapes,
//! strings, requantizer table names), and its *holes*: the integers at the
//! keys an emitter declares variable (offsets, transfer ids, NE16 slots, job
//! indices) that fit a `u32`. A run of `count >= 2` blocks of `period`
//! consecutive items whose shapes repeat and whose holes are each
//! `base + k*delta` is a loop. Periods are not searched exhaustively: the
//! candidates at item `i` are the distances to the next occurrences of `i`'s
//! own shape (a layer's per-tile pattern repeats with the tile; double
//! buffering makes it repeat every second tile), at most [`MAX_HOPS`] of them
//! and at most [`MAX_PERIOD`] items away; the shortest one that repeats wins
//! (innermost loops first, the next level nests them). Runs of three or more
//! are found and nested first, runs of two only then over what is left: any
//! body repeated twice is trivially affine and would otherwise swallow the
//! start of a real loop.
//! Items no run covers stay single statements (edge tiles, the prologue and
//! epilogue of double buffering). The pass is then applied again to the
//! sequence of loops and singles (a loop is an item whose shape is its count,
//! its body's shapes and its deltas; its holes are the body's first-iteration
//! values), which nests tile rows inside tile columns, up to [`MAX_DEPTH`]
//! levels per phase. Cost: O(items · hops) shape comparisons, most failing at once.
//!
//! Invariant (tested on real programs): expanding the schedule
//! ([`Schedule::expand`]) gives back exactly the emitter's per-job values,
//! job for job, so the emitted loops run the Program's jobs in order.
//!
//! Range safety: every hole value is a real job's value and fits a `u32`
//! (larger integers are part of the shape). A hole renders as
//! `base + d1*k1 + ... - e1*m1 - ...`, positive terms first: each partial sum
//! is the value of the job at some point of the (rectangular) iteration box
//! with the remaining counters at 0, so no partial sum leaves `[0, u32::MAX]`
//! and the unsigned arithmetic never wraps.

use serde::Serialize;
use std::collections::HashMap;
use tera::{Map, Value};

/// Largest period tried.
pub const MAX_PERIOD: usize = 4096;
/// Next occurrences of an item's shape tried as periods.
pub const MAX_HOPS: usize = 48;
/// Nesting levels per phase (runs of three or more, then runs of two).
pub const MAX_DEPTH: usize = 3;

/// One item of a compressed schedule.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Step {
    /// Job `index` (for a loop body: its first iteration).
    Job(usize),
    /// `body` run `count` times; iteration `k` adds `k * deltas[t]` to the
    /// `t`-th hole of the body (holes in order, nested loops' included).
    Loop {
        count: u64,
        body: Vec<Step>,
        deltas: Vec<i64>,
    },
}

/// The flattened jobs of one emitter, and their compressed schedule.
pub struct Schedule {
    /// Key names whose integer values may vary between iterations.
    vary: &'static [&'static str],
    shape_ids: HashMap<String, u32>,
    /// Per shape: the first job's value (holes hold that job's numbers) and
    /// its hole count.
    exemplars: Vec<(Value, usize)>,
    shapes: Vec<u32>,
    starts: Vec<usize>,
    nums: Vec<u64>,
    texts: Vec<String>,
    pub steps: Vec<Step>,
}

/// One line of the rendered schedule: open a loop, close one, or a job.
#[derive(Serialize)]
pub struct Event {
    /// `open`, `close` or `job`.
    pub what: &'static str,
    /// Loop depth (0 = outermost) of an `open`/`close`; of a job, the number
    /// of enclosing loops.
    pub depth: usize,
    pub count: u64,
    /// Job: its index (first iteration inside loops) and comment text.
    pub first: usize,
    pub text: String,
    /// Job: the render data, holes either numbers or
    /// `{"base": b, "terms": [[depth, delta], ...]}` (positive deltas first).
    pub job: Value,
}

impl Schedule {
    pub fn new(vary: &'static [&'static str]) -> Schedule {
        Schedule {
            vary,
            shape_ids: HashMap::new(),
            exemplars: Vec::new(),
            shapes: Vec::new(),
            starts: vec![0],
            nums: Vec::new(),
            texts: Vec::new(),
            steps: Vec::new(),
        }
    }

    /// Appends the next job's render data. A job that is not `loopable`
    /// (an aborting stub) gets a shape of its own and stays a single statement.
    pub fn push(&mut self, value: Value, text: String, loopable: bool) {
        let mut shape = String::new();
        let before = self.nums.len();
        flatten(&value, None, self.vary, &mut shape, &mut self.nums);
        let holes = self.nums.len() - before;
        let id = if loopable {
            match self.shape_ids.get(&shape) {
                Some(&id) => id,
                None => {
                    let id = self.exemplars.len() as u32;
                    self.exemplars.push((value, holes));
                    self.shape_ids.insert(shape, id);
                    id
                }
            }
        } else {
            self.exemplars.push((value, holes));
            (self.exemplars.len() - 1) as u32
        };
        self.shapes.push(id);
        self.starts.push(self.nums.len());
        self.texts.push(text);
    }

    /// Finds the loops (see the module docs).
    pub fn compress(&mut self) {
        // Level 0: the jobs.
        let mut level = Level {
            shapes: self.shapes.clone(),
            starts: self.starts.clone(),
            nums: self.nums.clone(),
        };
        let mut steps: Vec<Step> = (0..self.shapes.len()).map(Step::Job).collect();
        // Runs of three or more first, nested as deep as they go; then runs
        // of two over what is left.
        let passes = [3; MAX_DEPTH].into_iter().chain([2; MAX_DEPTH]);
        let mut min_count_done = 0;
        for min_count in passes {
            if min_count == min_count_done {
                continue;
            }
            let pieces = find_runs(&level, min_count);
            if pieces.iter().all(|p| matches!(p, Piece::One(_))) {
                // This phase is done; go on with the next.
                min_count_done = min_count;
                continue;
            }
            let mut keys: HashMap<Vec<i64>, u32> = HashMap::new();
            let mut next = Level {
                shapes: Vec::new(),
                starts: vec![0],
                nums: Vec::new(),
            };
            let mut taken: Vec<Option<Step>> = steps.into_iter().map(Some).collect();
            let mut next_steps = Vec::new();
            for piece in pieces {
                let (key, range, step) = match piece {
                    Piece::One(i) => (
                        vec![0, i64::from(level.shapes[i])],
                        level.starts[i]..level.starts[i + 1],
                        taken[i].take(),
                    ),
                    Piece::Run {
                        first,
                        period,
                        count,
                        deltas,
                    } => {
                        let mut key = vec![1, count as i64, period as i64];
                        key.extend(
                            level.shapes[first..first + period]
                                .iter()
                                .map(|&s| s as i64),
                        );
                        key.extend(&deltas);
                        let body = (first..first + period)
                            .filter_map(|i| taken[i].take())
                            .collect();
                        for t in taken
                            .iter_mut()
                            .skip(first + period)
                            .take((count - 1) * period)
                        {
                            *t = None;
                        }
                        (
                            key,
                            level.starts[first]..level.starts[first + period],
                            Some(Step::Loop {
                                count: count as u64,
                                body,
                                deltas,
                            }),
                        )
                    }
                };
                let n = keys.len() as u32;
                next.shapes.push(*keys.entry(key).or_insert(n));
                next.nums.extend_from_slice(&level.nums[range]);
                next.starts.push(next.nums.len());
                next_steps.extend(step);
            }
            steps = next_steps;
            level = next;
        }
        self.steps = steps;
    }

    fn holes(&self, job: usize) -> usize {
        self.starts[job + 1] - self.starts[job]
    }

    /// Every job the schedule runs, in order: (job's shape exemplar, its
    /// hole values). Equal to the pushed jobs (the module invariant).
    pub fn expand(&self) -> Vec<(usize, Vec<u64>)> {
        let mut out = Vec::new();
        self.expand_into(&self.steps, &[], &mut out);
        out
    }

    fn expand_into(&self, steps: &[Step], add: &[i64], out: &mut Vec<(usize, Vec<u64>)>) {
        // `add`: per hole of `steps` in order, what the enclosing iterations add.
        let mut at = 0;
        for s in steps {
            let h = self.step_holes(s);
            match s {
                Step::Job(j) => {
                    let base = &self.nums[self.starts[*j]..self.starts[j + 1]];
                    let v = base
                        .iter()
                        .enumerate()
                        .map(|(t, &b)| (b as i64 + add.get(at + t).copied().unwrap_or(0)) as u64)
                        .collect();
                    out.push((self.shapes[*j] as usize, v));
                }
                Step::Loop {
                    count,
                    body,
                    deltas,
                } => {
                    for k in 0..*count as i64 {
                        let inner: Vec<i64> = (0..h)
                            .map(|t| add.get(at + t).copied().unwrap_or(0) + k * deltas[t])
                            .collect();
                        self.expand_into(body, &inner, out);
                    }
                }
            }
            at += h;
        }
    }

    fn step_holes(&self, s: &Step) -> usize {
        match s {
            Step::Job(j) => self.holes(*j),
            Step::Loop { body, .. } => body.iter().map(|b| self.step_holes(b)).sum(),
        }
    }

    /// Shape ids of the pushed jobs and their hole values, in order (what
    /// [`Schedule::expand`] must give back).
    pub fn pushed(&self) -> Vec<(usize, Vec<u64>)> {
        (0..self.shapes.len())
            .map(|j| {
                (
                    self.shapes[j] as usize,
                    self.nums[self.starts[j]..self.starts[j + 1]].to_vec(),
                )
            })
            .collect()
    }

    /// The value job `j` was pushed with, rebuilt from its shape and holes.
    pub fn job_value(&self, j: usize) -> Value {
        self.rebuild(
            self.shapes[j] as usize,
            &self.nums[self.starts[j]..self.starts[j + 1]],
        )
    }

    /// The value of a job of shape `shape` with hole values `holes` (an item
    /// of [`Schedule::expand`]).
    pub fn rebuild(&self, shape: usize, holes: &[u64]) -> Value {
        let nums: Vec<Hole> = holes
            .iter()
            .map(|&n| Hole {
                base: n,
                terms: Vec::new(),
            })
            .collect();
        let (ex, _) = &self.exemplars[shape];
        fill(ex, None, self.vary, &mut nums.into_iter())
    }

    /// The schedule as a flat list of loop opens/closes and jobs.
    pub fn events(&self) -> Vec<Event> {
        let mut out = Vec::new();
        self.events_into(&self.steps, &[], 0, &mut out);
        out
    }

    /// `terms[t]`: the (depth, delta) pairs the enclosing loops add to hole `t`.
    fn events_into(
        &self,
        steps: &[Step],
        terms: &[Vec<(usize, i64)>],
        depth: usize,
        out: &mut Vec<Event>,
    ) {
        let mut at = 0;
        for s in steps {
            let h = self.step_holes(s);
            let mine = |t: usize| terms.get(at + t).cloned().unwrap_or_default();
            match s {
                Step::Job(j) => {
                    let holes = (0..h).map(|t| {
                        let mut tm: Vec<(usize, i64)> =
                            mine(t).into_iter().filter(|x| x.1 != 0).collect();
                        // Positive deltas first (see the module docs).
                        tm.sort_by_key(|&(d, delta)| (delta < 0, d));
                        Hole {
                            base: self.nums[self.starts[*j] + t],
                            terms: tm,
                        }
                    });
                    let (ex, _) = &self.exemplars[self.shapes[*j] as usize];
                    out.push(Event {
                        what: "job",
                        depth,
                        count: 0,
                        first: *j,
                        text: self.texts[*j].clone(),
                        job: fill(
                            ex,
                            None,
                            self.vary,
                            &mut holes.collect::<Vec<_>>().into_iter(),
                        ),
                    });
                }
                Step::Loop {
                    count,
                    body,
                    deltas,
                } => {
                    let inner: Vec<Vec<(usize, i64)>> = (0..h)
                        .map(|t| {
                            let mut v = mine(t);
                            v.push((depth, deltas[t]));
                            v
                        })
                        .collect();
                    let open = |what| Event {
                        what,
                        depth,
                        count: *count,
                        first: 0,
                        text: String::new(),
                        job: Value::Null,
                    };
                    out.push(open("open"));
                    self.events_into(body, &inner, depth + 1, out);
                    out.push(open("close"));
                }
            }
            at += h;
        }
    }
}

struct Hole {
    base: u64,
    terms: Vec<(usize, i64)>,
}

fn is_hole(v: &Value, key: Option<&str>, vary: &[&str]) -> Option<u64> {
    let n = v.as_u64()?;
    (key.is_some_and(|k| vary.contains(&k)) && n <= u64::from(u32::MAX)).then_some(n)
}

/// Writes `v`'s shape (holes as `#`) and pushes its holes, in a fixed order.
fn flatten(v: &Value, key: Option<&str>, vary: &[&str], shape: &mut String, nums: &mut Vec<u64>) {
    if let Some(n) = is_hole(v, key, vary) {
        shape.push('#');
        nums.push(n);
        return;
    }
    match v {
        Value::Array(a) => {
            shape.push('[');
            for x in a {
                flatten(x, key, vary, shape, nums);
                shape.push(',');
            }
            shape.push(']');
        }
        Value::Object(m) => {
            shape.push('{');
            for (k, x) in m {
                shape.push_str(k);
                shape.push(':');
                flatten(x, Some(k), vary, shape, nums);
                shape.push(',');
            }
            shape.push('}');
        }
        other => shape.push_str(&other.to_string()),
    }
}

/// `v` with its holes (in [`flatten`]'s order) replaced from `holes`.
fn fill(
    v: &Value,
    key: Option<&str>,
    vary: &[&str],
    holes: &mut impl Iterator<Item = Hole>,
) -> Value {
    if is_hole(v, key, vary).is_some() {
        let Some(h) = holes.next() else {
            return v.clone();
        };
        if h.terms.is_empty() {
            return Value::from(h.base);
        }
        let mut m = Map::new();
        m.insert("base".into(), Value::from(h.base));
        m.insert(
            "terms".into(),
            Value::Array(
                h.terms
                    .iter()
                    .map(|&(d, delta)| Value::Array(vec![Value::from(d), Value::from(delta)]))
                    .collect(),
            ),
        );
        return Value::Object(m);
    }
    match v {
        Value::Array(a) => Value::Array(a.iter().map(|x| fill(x, key, vary, holes)).collect()),
        Value::Object(m) => Value::Object(
            m.iter()
                .map(|(k, x)| (k.clone(), fill(x, Some(k), vary, holes)))
                .collect(),
        ),
        other => other.clone(),
    }
}

/// Items of one nesting level: shape ids and hole values.
struct Level {
    shapes: Vec<u32>,
    starts: Vec<usize>,
    nums: Vec<u64>,
}

enum Piece {
    One(usize),
    Run {
        first: usize,
        period: usize,
        count: usize,
        deltas: Vec<i64>,
    },
}

fn find_runs(l: &Level, min_count: usize) -> Vec<Piece> {
    let n = l.shapes.len();
    // next[i]: the next item with i's shape.
    let mut next = vec![usize::MAX; n];
    let mut last: HashMap<u32, usize> = HashMap::new();
    for i in (0..n).rev() {
        if let Some(&j) = last.get(&l.shapes[i]) {
            next[i] = j;
        }
        last.insert(l.shapes[i], i);
    }
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        let mut best: Option<(usize, usize, Vec<i64>)> = None;
        let mut j = i;
        for _ in 0..MAX_HOPS {
            j = next[j];
            if j == usize::MAX || j - i > MAX_PERIOD || i + 2 * (j - i) > n {
                break;
            }
            let p = j - i;
            // The shortest period repeating `min_count` times or more
            // (periods grow with the hops).
            if let Some((count, deltas)) = run_at(l, i, p) {
                if count >= min_count {
                    best = Some((count, p, deltas));
                    break;
                }
            }
        }
        match best {
            Some((count, period, deltas)) => {
                out.push(Piece::Run {
                    first: i,
                    period,
                    count,
                    deltas,
                });
                i += count * period;
            }
            None => {
                out.push(Piece::One(i));
                i += 1;
            }
        }
    }
    out
}

/// The repetitions (>= 2) of the `p` items at `i` with affine holes, and
/// their deltas.
fn run_at(l: &Level, i: usize, p: usize) -> Option<(usize, Vec<i64>)> {
    let body = &l.shapes[i..i + p];
    if &l.shapes[i + p..i + 2 * p] != body {
        return None;
    }
    let (a, b) = (l.starts[i], l.starts[i + p]);
    let h = b - a;
    if l.starts[i + 2 * p] - b != h {
        return None;
    }
    let base = &l.nums[a..b];
    let deltas: Vec<i64> = (0..h)
        .map(|t| l.nums[b + t] as i64 - base[t] as i64)
        .collect();
    let mut count = 2;
    while i + (count + 1) * p <= l.shapes.len() {
        let s = i + count * p;
        if &l.shapes[s..s + p] != body {
            break;
        }
        let at = l.starts[s];
        let k = count as i64;
        let ok = (0..h).all(|t| l.nums[at + t] as i64 == base[t] as i64 + k * deltas[t]);
        if !ok {
            break;
        }
        count += 1;
    }
    Some((count, deltas))
}

#[cfg(test)]
mod tests {
    use super::*;

    const VARY: &[&str] = &["index", "offset"];

    fn job(index: u64, kind: &str, offset: u64) -> Value {
        let mut m = Map::new();
        m.insert("index".into(), Value::from(index));
        m.insert("kind".into(), Value::from(kind));
        m.insert("offset".into(), Value::from(offset));
        Value::Object(m)
    }

    fn schedule(jobs: &[(&str, u64)]) -> Schedule {
        let mut s = Schedule::new(VARY);
        for (i, (kind, off)) in jobs.iter().enumerate() {
            s.push(job(i as u64, kind, *off), format!("j{i}"), true);
        }
        s.compress();
        assert_eq!(s.expand(), s.pushed(), "expansion gives back the jobs");
        s
    }

    fn loop_of(count: u64, body: Vec<Step>, deltas: Vec<i64>) -> Step {
        Step::Loop {
            count,
            body,
            deltas,
        }
    }

    #[test]
    fn finds_the_period_of_a_tile_pattern() {
        // Prologue, 5 tiles of (dma, kernel, wait), epilogue.
        let mut jobs = vec![("barrier", 0)];
        for t in 0..5 {
            jobs.extend([
                ("dma", 0x100 * t),
                ("kernel", 0x40 + 0x100 * t),
                ("wait", 0),
            ]);
        }
        jobs.push(("barrier", 7));
        let s = schedule(&jobs);
        assert_eq!(
            s.steps,
            vec![
                Step::Job(0),
                loop_of(
                    5,
                    vec![Step::Job(1), Step::Job(2), Step::Job(3)],
                    vec![3, 0x100, 3, 0x100, 3, 0]
                ),
                Step::Job(16),
            ]
        );
    }

    #[test]
    fn a_non_affine_field_breaks_the_run() {
        // Offsets 0, 16, 32, 40, 56: affine for three, then the step changes.
        let offs = [0, 16, 32, 40, 56, 72];
        let jobs: Vec<(&str, u64)> = offs.iter().map(|&o| ("dma", o)).collect();
        let s = schedule(&jobs);
        // Two loops of three, the second 40 bytes on: nested (twice).
        assert_eq!(
            s.steps,
            vec![loop_of(
                2,
                vec![loop_of(3, vec![Step::Job(0)], vec![1, 16])],
                vec![3, 40]
            )]
        );
        // A differing string (kind) breaks it too.
        let s = schedule(&[("dma", 0), ("dma", 4), ("wait", 8), ("dma", 12)]);
        assert_eq!(
            s.steps,
            vec![
                loop_of(2, vec![Step::Job(0)], vec![1, 4]),
                Step::Job(2),
                Step::Job(3)
            ]
        );
    }

    #[test]
    fn double_buffering_alternates_and_needs_two_tiles() {
        // Offsets alternate between two buffers: period two tiles.
        let jobs: Vec<(&str, u64)> = (0..8).map(|t| ("dma", (t % 2) * 0x80)).collect();
        let s = schedule(&jobs);
        assert_eq!(
            s.steps,
            vec![loop_of(
                4,
                vec![Step::Job(0), Step::Job(1)],
                vec![2, 0, 2, 0]
            )]
        );
    }

    #[test]
    fn rows_nest_inside_columns() {
        // 3 rows of (4 tiles + an edge tile of another kind).
        let mut jobs = Vec::new();
        for r in 0..3 {
            for c in 0..4 {
                jobs.push(("kernel", 0x1000 * r + 0x10 * c));
            }
            jobs.push(("edge", 0x1000 * r + 0x40));
        }
        let s = schedule(&jobs);
        assert_eq!(
            s.steps,
            vec![loop_of(
                3,
                vec![loop_of(4, vec![Step::Job(0)], vec![1, 0x10]), Step::Job(4)],
                vec![5, 0x1000, 5, 0x1000]
            )]
        );
        let ev = s.events();
        let whats: Vec<&str> = ev.iter().map(|e| e.what).collect();
        assert_eq!(whats, ["open", "open", "job", "close", "job", "close"]);
        // The inner job's offset: base 0, +0x10 per inner, +0x1000 per outer.
        let off = &ev[2].job["offset"];
        assert_eq!(off["base"], 0);
        assert_eq!(off["terms"], serde_json::json!([[0, 0x1000], [1, 0x10]]));
    }

    #[test]
    fn negative_deltas_come_last_and_stubs_stay_single() {
        let mut s = Schedule::new(VARY);
        for (i, o) in [0x30u64, 0x20, 0x10].iter().enumerate() {
            s.push(job(i as u64, "dma", *o), String::new(), true);
        }
        s.push(job(3, "stub", 0), String::new(), false);
        s.push(job(4, "stub", 0), String::new(), false);
        s.compress();
        assert_eq!(s.expand(), s.pushed());
        assert_eq!(s.steps.len(), 3, "{:?}", s.steps);
        let ev = s.events();
        assert_eq!(ev[1].job["offset"]["terms"], serde_json::json!([[0, -16]]));
        assert_eq!(ev[1].job["index"]["terms"], serde_json::json!([[0, 1]]));
        assert_eq!(s.job_value(4), job(4, "stub", 0));
    }

    #[test]
    fn large_numbers_are_part_of_the_shape() {
        let big = u64::from(u32::MAX) + 1;
        let s = schedule(&[("dma", big), ("dma", big + 8), ("dma", big + 16)]);
        assert!(s.steps.iter().all(|x| matches!(x, Step::Job(_))));
    }
}
