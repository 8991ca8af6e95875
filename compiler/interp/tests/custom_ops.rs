//! The ai.gapc custom ops (PatchCorr, BundleAdjust): the committed one-node
//! models on their test inputs against the NumPy-reference goldens, plus
//! hand-checked and synthetic cases.

use gapc_interp::{eval_op, run};
use gapc_ir::{Op, Tensor};
use std::path::{Path, PathBuf};

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

/// max|a−b| / max|b|.
fn rel_err(got: &Tensor, want: &Tensor) -> f64 {
    assert_eq!(got.dims(), want.dims());
    let (g, w) = (got.data().to_f64_vec(), want.data().to_f64_vec());
    let scale = w.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
    g.iter()
        .zip(&w)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

/// Runs models/onnx/<name>.onnx on sample 0 of its test.npz; returns the
/// named outputs with their goldens.
fn run_model(name: &str) -> Vec<(String, Tensor, Tensor)> {
    let dir = models_dir();
    let bytes = std::fs::read(dir.join(format!("onnx/{name}.onnx"))).unwrap();
    let graph = gapc_onnx::import(&bytes, &gapc_onnx::NoExternalData)
        .unwrap()
        .graph;
    let npz = std::fs::read(dir.join(format!("data/{name}/test.npz"))).unwrap();
    let inputs: Vec<(String, Tensor)> = gapc_tensorio::read_npz(&npz)
        .unwrap()
        .into_iter()
        .map(|(n, t)| (n, t.sample(0).unwrap()))
        .collect();
    run(&graph, &inputs)
        .unwrap()
        .into_iter()
        .map(|(n, t)| {
            let golden = std::fs::read(dir.join(format!("golden/{name}/{n}.npy"))).unwrap();
            let want = gapc_tensorio::read_npy(&golden).unwrap();
            (n, t, want)
        })
        .collect()
}

#[test]
fn patchcorr_model_matches_reference() {
    let outs = run_model("patchcorr");
    assert_eq!(outs.len(), 1);
    let (name, got, want) = &outs[0];
    assert_eq!(name, "corr");
    assert_eq!(got.dims(), &[24, 7, 7, 3, 3]);
    let err = rel_err(got, want);
    println!("patchcorr corr: rel err {err:.3e}");
    assert!(err <= 1e-5, "corr rel err {err}");
}

/// BundleAdjust in f64 differs from the reference only by summation order;
/// the outputs are rounded to f32 (half-ulp 6e-8 relative), so anything
/// above a few f32 ulps would be a real discrepancy.
const BA_TOLERANCE: f64 = 1e-6;

#[test]
fn bundleadjust_model_matches_reference() {
    let outs = run_model("bundleadjust");
    let names: Vec<&str> = outs.iter().map(|o| o.0.as_str()).collect();
    assert_eq!(names, ["poses_out", "patches_out"]);
    for (name, got, want) in &outs {
        let err = rel_err(got, want);
        println!("bundleadjust {name}: rel err {err:.3e}");
        assert!(err <= BA_TOLERANCE, "{name} rel err {err}");
    }
}

// ----------------------------------------------------------- PatchCorr unit

fn f32t(dims: &[usize], v: Vec<f32>) -> Tensor {
    Tensor::from_f32(dims.to_vec(), v).unwrap()
}

fn i64t(v: Vec<i64>) -> Tensor {
    Tensor::vec_i64(v)
}

fn patch_corr(radius: usize, ins: [&Tensor; 5]) -> Result<Tensor, String> {
    let ins: Vec<Option<&Tensor>> = ins.into_iter().map(Some).collect();
    eval_op(&Op::PatchCorr { radius }, &ins)
        .map(|mut v| v.remove(0))
        .map_err(|e| e.0)
}

/// A 1-channel-pair (C = 2) single-edge setup: gmap patch pixel (py,px) has
/// features (g0, g1); fmap[c, y, x] = c·100 + y·10 + x on a 4×5 map.
fn small_setup() -> (Tensor, Tensor) {
    let gmap = f32t(
        &[1, 2, 3, 3],
        (0..18).map(|i| if i < 9 { 1.0 } else { 0.5 }).collect(),
    );
    let (h, w) = (4usize, 5usize);
    let mut f = Vec::new();
    for c in 0..2 {
        for y in 0..h {
            for x in 0..w {
                f.push((c * 100 + y * 10 + x) as f32);
            }
        }
    }
    (gmap, f32t(&[1, 2, h, w], f))
}

/// The dot-product map at integer (x, y), 0 outside the 5×4 map.
fn dot_at(x: i64, y: i64) -> f32 {
    if (0..5).contains(&x) && (0..4).contains(&y) {
        let v0 = (y * 10 + x) as f32;
        let v1 = (100 + y * 10 + x) as f32;
        v0 + 0.5 * v1
    } else {
        0.0
    }
}

#[test]
fn patchcorr_integer_coords_sample_the_dot_map() {
    let (gmap, fmap) = small_setup();
    // Every patch pixel at (x, y) = (2, 1): the blend is the identity, so
    // corr[dy, dx] = dot(2 + dx − 1, 1 + dy − 1) with radius 1.
    let mut c = vec![2.0f32; 9];
    c.extend(vec![1.0f32; 9]);
    let coords = f32t(&[1, 2, 3, 3], c);
    let (kk, jj) = (i64t(vec![0]), i64t(vec![0]));
    let out = patch_corr(1, [&gmap, &fmap, &coords, &kk, &jj]).unwrap();
    assert_eq!(out.dims(), &[1, 3, 3, 3, 3]);
    let o = out.as_f32().unwrap();
    for dy in 0..3 {
        for dx in 0..3 {
            let want = dot_at(2 + dx as i64 - 1, 1 + dy as i64 - 1);
            for pix in 0..9 {
                assert_eq!(
                    o[(dy * 3 + dx) * 9 + pix],
                    want,
                    "dy {dy} dx {dx} pix {pix}"
                );
            }
        }
    }
    // Hand values: dot(1,0) = 1 + 0.5·101 = 51.5; dot(3,2) = 23 + 0.5·123 = 84.5.
    assert_eq!(o[0], 51.5);
    assert_eq!(o[8 * 9], 84.5);
}

#[test]
fn patchcorr_fractional_coords_blend_and_zero_border() {
    let (gmap, fmap) = small_setup();
    // Pixel 0 at (x, y) = (0.25, 2.5): with radius 1 taps reach x = −1 and
    // y = 4 (outside, read 0). Other pixels far outside → all zeros.
    let mut c = vec![-50.0f32; 18];
    c[0] = 0.25;
    c[9] = 2.5;
    let coords = f32t(&[1, 2, 3, 3], c);
    let (kk, jj) = (i64t(vec![0]), i64t(vec![0]));
    let out = patch_corr(1, [&gmap, &fmap, &coords, &kk, &jj]).unwrap();
    let o = out.as_f32().unwrap();
    let (ax, ay) = (0.25f32, 0.5f32);
    for dy in 0..3i64 {
        for dx in 0..3i64 {
            let (x0, y0) = (dx - 1, 2 + dy - 1);
            let want = (1.0 - ay) * (1.0 - ax) * dot_at(x0, y0)
                + (1.0 - ay) * ax * dot_at(x0 + 1, y0)
                + ay * (1.0 - ax) * dot_at(x0, y0 + 1)
                + ay * ax * dot_at(x0 + 1, y0 + 1);
            let got = o[((dy * 3 + dx) * 9) as usize];
            assert!(
                (got - want).abs() <= 1e-5 * want.abs().max(1.0),
                "dy {dy} dx {dx}: {got} vs {want}"
            );
            for pix in 1..9 {
                assert_eq!(o[((dy * 3 + dx) * 9) as usize + pix], 0.0);
            }
        }
    }
    // A hand value: (dy, dx) = (0, 0) samples (−0.75, 1.5): taps x ∈ {−1, 0},
    // y ∈ {1, 2}; only x = 0 is inside: 0.5·0.25·(dot(0,1) + dot(0,2)) =
    // 0.125·(65 + 80) = 18.125.
    assert_eq!(o[0], 18.125);
    // (dy, dx) = (2, 2) samples (1.25, 3.5): row y = 4 is outside.
    let want = 0.5 * (0.75 * dot_at(1, 3) + 0.25 * dot_at(2, 3));
    assert_eq!(o[8 * 9], want);
}

#[test]
fn patchcorr_rejects_bad_inputs() {
    let (gmap, fmap) = small_setup();
    let coords = f32t(&[1, 2, 3, 3], vec![1.0; 18]);
    let (k0, j0) = (i64t(vec![0]), i64t(vec![0]));
    let err = patch_corr(3, [&gmap, &fmap, &coords, &i64t(vec![1]), &j0]).unwrap_err();
    assert!(err.contains("'kk'[0] = 1 is out of range 0..1"), "{err}");
    let err = patch_corr(3, [&gmap, &fmap, &coords, &k0, &i64t(vec![-1])]).unwrap_err();
    assert!(err.contains("'jj'[0] = -1"), "{err}");
    let mut c = vec![1.0f32; 18];
    c[5] = f32::NAN;
    let err = patch_corr(3, [&gmap, &fmap, &f32t(&[1, 2, 3, 3], c), &k0, &j0]).unwrap_err();
    assert!(
        err.contains("'coords'") && err.contains("non-finite"),
        "{err}"
    );
    let wrong_c = f32t(&[1, 3, 4, 5], vec![0.0; 60]);
    let err = patch_corr(3, [&gmap, &wrong_c, &coords, &k0, &j0]).unwrap_err();
    assert!(err.contains("'fmap' must have shape [_, 2, _, _]"), "{err}");
    let err = patch_corr(3, [&gmap, &fmap, &coords, &i64t(vec![0, 0]), &j0]).unwrap_err();
    assert!(err.contains("'kk' must have shape [1]"), "{err}");
    let float_idx = f32t(&[1], vec![0.0]);
    let err = patch_corr(3, [&gmap, &fmap, &coords, &float_idx, &j0]).unwrap_err();
    assert!(err.contains("'kk' must be int64"), "{err}");
}

// -------------------------------------------------------- BundleAdjust unit

struct Problem {
    poses: Vec<[f64; 7]>,
    patches: Vec<[f64; 3]>,
    intr: [f64; 4],
    edges: Vec<(usize, usize, usize)>,
}

fn rot(q: &[f64]) -> [[f64; 3]; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let (x, y, z, w) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Projects patch k (centre in frame i at inverse depth d) into frame j:
/// back-projects to world and maps with T_j, independently of the op's
/// relative-pose formulation. None if behind the camera.
fn project(
    p: &Problem,
    poses: &[[f64; 7]],
    patches: &[[f64; 3]],
    e: (usize, usize, usize),
) -> Option<[f64; 2]> {
    let (i, j, k) = e;
    let [fx, fy, cx, cy] = p.intr;
    let [u, v, d] = patches[k];
    let xc = [(u - cx) / fx / d, (v - cy) / fy / d, 1.0 / d]; // point in camera i
    let (ri, ti) = (rot(&poses[i][3..]), &poses[i][..3]);
    // X_w = R_iᵀ (x_c − t_i)
    let diff = [xc[0] - ti[0], xc[1] - ti[1], xc[2] - ti[2]];
    let xw: Vec<f64> = (0..3)
        .map(|c| (0..3).map(|r| ri[r][c] * diff[r]).sum())
        .collect();
    let (rj, tj) = (rot(&poses[j][3..]), &poses[j][..3]);
    let xj: Vec<f64> = (0..3)
        .map(|r| (0..3).map(|c| rj[r][c] * xw[c]).sum::<f64>() + tj[r])
        .collect();
    (xj[2] > 0.05).then(|| [fx * xj[0] / xj[2] + cx, fy * xj[1] / xj[2] + cy])
}

/// A small window: 4 poses looking roughly along +z, 3 patches per frame,
/// every patch seen from every other frame.
fn synthetic() -> Problem {
    let mut poses = Vec::new();
    for n in 0..4 {
        let a = 0.03 * n as f64; // small rotation about y, growing per frame
        let (s, c) = ((a / 2.0).sin(), (a / 2.0).cos());
        let q = [0.01 * n as f64 * s, s, 0.0, c];
        poses.push([
            -0.2 * n as f64,
            0.05 * n as f64,
            0.1 * n as f64,
            q[0],
            q[1],
            q[2],
            q[3],
        ]);
    }
    let intr = [80.0, 82.0, 40.0, 30.0];
    let mut patches = Vec::new();
    let mut edges = Vec::new();
    for src in 0..4 {
        for m in 0..3 {
            let k = patches.len();
            let u = 15.0 + 22.0 * m as f64 + 3.0 * src as f64;
            let v = 12.0 + 13.0 * ((m + src) % 3) as f64;
            let d = 0.2 + 0.07 * ((m * 5 + src) % 4) as f64;
            patches.push([u, v, d]);
            for tgt in 0..4 {
                if tgt != src {
                    edges.push((src, tgt, k));
                }
            }
        }
    }
    Problem {
        poses,
        patches,
        intr,
        edges,
    }
}

/// Runs BundleAdjust with t0 = 1, unit weights and lmbda = ep = `damping`.
fn ba(
    p: &Problem,
    poses: &[[f64; 7]],
    patches: &[[f64; 3]],
    target: &[[f64; 2]],
    (iterations, damping): (usize, f32),
) -> Result<(Vec<f32>, Vec<f32>), String> {
    let flat = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<f32>>();
    let e = p.edges.len();
    let ins = [
        f32t(
            &[poses.len(), 7],
            flat(poses.iter().flatten().copied().collect()),
        ),
        f32t(
            &[patches.len(), 3],
            flat(patches.iter().flatten().copied().collect()),
        ),
        f32t(&[4], flat(p.intr.to_vec())),
        f32t(
            &[target.len(), 2],
            flat(target.iter().flatten().copied().collect()),
        ),
        f32t(&[e, 2], vec![1.0; 2 * e]),
        i64t(p.edges.iter().map(|x| x.0 as i64).collect()),
        i64t(p.edges.iter().map(|x| x.1 as i64).collect()),
        i64t(p.edges.iter().map(|x| x.2 as i64).collect()),
    ];
    let ins: Vec<Option<&Tensor>> = ins.iter().map(Some).collect();
    let op = Op::BundleAdjust {
        t0: 1,
        iterations,
        lmbda: damping,
        ep: damping,
    };
    let out = eval_op(&op, &ins).map_err(|e| e.0)?;
    assert_eq!(out[0].dims(), &[poses.len(), 7]);
    assert_eq!(out[1].dims(), &[patches.len(), 3]);
    Ok((
        out[0].as_f32().unwrap().to_vec(),
        out[1].as_f32().unwrap().to_vec(),
    ))
}

/// The problem's poses/patches after rounding to f32 (what the op sees).
fn rounded(p: &Problem) -> (Vec<[f64; 7]>, Vec<[f64; 3]>) {
    let r = |x: &f64| *x as f32 as f64;
    (
        p.poses.iter().map(|q| q.map(|x| r(&x))).collect(),
        p.patches.iter().map(|q| q.map(|x| r(&x))).collect(),
    )
}

#[test]
fn bundleadjust_noise_free_problem_is_a_fixed_point() {
    let p = synthetic();
    let (poses, patches) = rounded(&p);
    let target: Vec<[f64; 2]> = p
        .edges
        .iter()
        .map(|&e| project(&p, &poses, &patches, e).unwrap())
        .collect();
    let (po, pa) = ba(&p, &poses, &patches, &target, (3, 1e-4)).unwrap();
    let max_pose = po
        .iter()
        .zip(poses.iter().flatten())
        .fold(0f64, |m, (a, b)| m.max((*a as f64 - b).abs()));
    let max_depth = pa
        .iter()
        .zip(patches.iter().flatten())
        .fold(0f64, |m, (a, b)| m.max((*a as f64 - b).abs()));
    assert!(max_pose <= 1e-6, "poses moved by {max_pose}");
    assert!(max_depth <= 1e-6, "patches moved by {max_depth}");
}

/// Mean reprojection error of all edges.
fn reproj_rms(p: &Problem, poses: &[[f64; 7]], patches: &[[f64; 3]], target: &[[f64; 2]]) -> f64 {
    let mut s = 0.0;
    for (e, t) in p.edges.iter().zip(target) {
        let x = project(p, poses, patches, *e).unwrap();
        s += (x[0] - t[0]).powi(2) + (x[1] - t[1]).powi(2);
    }
    (s / p.edges.len() as f64).sqrt()
}

#[test]
fn bundleadjust_recovers_perturbed_poses_and_depths() {
    let p = synthetic();
    let (truth_poses, truth_patches) = rounded(&p);
    let target: Vec<[f64; 2]> = p
        .edges
        .iter()
        .map(|&e| project(&p, &truth_poses, &truth_patches, e).unwrap())
        .collect();
    // Perturb the optimised poses (translation and rotation) and the depths.
    let mut poses = truth_poses.clone();
    for (n, q) in poses.iter_mut().enumerate().skip(1) {
        q[0] += 0.01 * n as f64;
        q[2] -= 0.008;
        q[4] += 0.004; // small extra rotation about y (normalised by the op)
    }
    let mut patches = truth_patches.clone();
    for (k, x) in patches.iter_mut().enumerate() {
        x[2] *= 1.0 + 0.05 * ((k % 3) as f64 - 1.0);
    }
    let before = reproj_rms(&p, &poses, &patches, &target);
    let (po, pa) = ba(&p, &poses, &patches, &target, (8, 1e-4)).unwrap();
    let po: Vec<[f64; 7]> = po
        .chunks(7)
        .map(|c| std::array::from_fn(|i| c[i] as f64))
        .collect();
    let pa: Vec<[f64; 3]> = pa
        .chunks(3)
        .map(|c| std::array::from_fn(|i| c[i] as f64))
        .collect();
    let after = reproj_rms(&p, &po, &pa, &target);
    println!("synthetic BA: reprojection rms {before:.3} px -> {after:.3e} px");
    assert!(before > 0.5, "perturbation too small: {before}");
    assert!(
        after < 1e-3 * before,
        "reprojection rms {before} -> {after}"
    );
    // The fixed pose is untouched; u, v are untouched.
    assert_eq!(po[0], poses[0].map(|x| x as f32 as f64));
    for (a, b) in pa.iter().zip(&patches) {
        assert_eq!(a[..2], b[..2]);
    }
}

#[test]
fn bundleadjust_reports_indefinite_system_and_bad_indices() {
    let mut p = synthetic();
    // Pose 3 observes nothing: with ep = lmbda = 0 its block is singular.
    p.edges.retain(|e| e.0 != 3 && e.1 != 3);
    p.patches.truncate(9);
    let (poses, patches) = rounded(&p);
    let target: Vec<[f64; 2]> = p
        .edges
        .iter()
        .map(|&e| project(&p, &poses, &patches, e).unwrap())
        .collect();
    let err = ba(&p, &poses, &patches, &target, (2, 0.0)).unwrap_err();
    assert!(
        err.contains("BundleAdjust iteration 0")
            && err.contains("not positive definite")
            && err.contains("pose 3"),
        "{err}"
    );
    // With the default damping the same problem solves.
    assert!(ba(&p, &poses, &patches, &target, (2, 1e-4)).is_ok());
    // A patch index past the end is an error, not a panic.
    p.edges.push((0, 1, 9));
    let mut target = target;
    target.push([0.0, 0.0]);
    let err = ba(&p, &poses, &patches, &target, (2, 1e-4)).unwrap_err();
    assert!(
        err.contains("'kk'") && err.contains("= 9 is out of range 0..9"),
        "{err}"
    );
    let err = ba(&p, &poses, &patches, &target[..1], (2, 1e-4)).unwrap_err();
    assert!(
        err.contains("'weight' must have shape [1, 2], got [19, 2]"),
        "{err}"
    );
}
