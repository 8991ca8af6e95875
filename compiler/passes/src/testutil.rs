//! Graph builders and a numerical before/after check for the pass tests.

use gapc_ir::{
    Activation, AutoPad, ConvAttrs, DType, Graph, Layout, NodeId, Op, PoolAttrs, Shape, Tensor,
    TensorType, ValueId,
};

pub fn unknown_f32() -> TensorType {
    TensorType::new(DType::F32, Shape::unknown())
}

pub fn input(g: &mut Graph, name: &str, dims: &[usize]) -> ValueId {
    g.add_input(name, TensorType::new(DType::F32, Shape::known(dims)))
}

pub fn input_i64(g: &mut Graph, name: &str, dims: &[usize]) -> ValueId {
    g.add_input(name, TensorType::new(DType::I64, Shape::known(dims)))
}

/// Deterministic pseudo-random values in [-1, 1).
pub fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

pub fn rand_tensor(dims: &[usize], seed: u64) -> Tensor {
    let n = dims.iter().product();
    Tensor::from_f32(dims.to_vec(), rand_vec(n, seed)).unwrap()
}

pub fn conv_attrs(k: usize, stride: usize) -> ConvAttrs {
    ConvAttrs {
        kernel: [k, k],
        strides: [stride, stride],
        pads: [k / 2; 4],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        group: 1,
        layout: Layout::Nchw,
        activation: Activation::None,
    }
}

pub fn pool_attrs(k: usize, stride: usize) -> PoolAttrs {
    PoolAttrs {
        kernel: [k, k],
        strides: [stride, stride],
        pads: [0; 4],
        dilations: [1, 1],
        auto_pad: AutoPad::NotSet,
        ceil_mode: false,
        count_include_pad: false,
        layout: Layout::Nchw,
    }
}

pub trait Build {
    /// Appends a node with one fresh output of unknown type.
    fn add(&mut self, op: Op, inputs: &[Option<ValueId>]) -> ValueId;
}

impl Build for Graph {
    fn add(&mut self, op: Op, inputs: &[Option<ValueId>]) -> ValueId {
        let name = format!("v{}", self.values.len());
        let y = self.add_value(name.clone(), unknown_f32());
        self.add_node(
            format!("/{}/{}", name, op.name()),
            op,
            inputs.to_vec(),
            vec![y],
        );
        y
    }
}

pub fn node(g: &mut Graph, op: Op, inputs: &[ValueId]) -> ValueId {
    let ins: Vec<_> = inputs.iter().map(|&v| Some(v)).collect();
    g.add(op, &ins)
}

/// A Conv with random weights [cout, cin/group, k, k] (and bias).
pub fn conv(
    g: &mut Graph,
    x: ValueId,
    cout: usize,
    cin: usize,
    seed: u64,
    bias: bool,
    attrs: ConvAttrs,
) -> (ValueId, NodeId) {
    let k = attrs.kernel;
    let w = g.add_const(
        format!("w{seed}"),
        rand_tensor(&[cout, cin / attrs.group, k[0], k[1]], seed),
    );
    let b = bias.then(|| g.add_const(format!("b{seed}"), rand_tensor(&[cout], seed + 100)));
    let y = g.add(Op::Conv(attrs), &[Some(x), Some(w), b]);
    (y, g.value(y).producer().unwrap())
}

pub fn static_of(g: &Graph, v: ValueId) -> Vec<usize> {
    g.value(v)
        .ty
        .shape
        .static_dims()
        .unwrap_or_else(|| panic!("{v} has no static shape: {}", g.value(v).ty))
}

/// Random inputs for every graph input (f32 in [-1,1), ints small, bools mixed).
pub fn random_inputs(g: &Graph, seed: u64) -> Vec<(String, Tensor)> {
    g.inputs
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let val = g.value(v);
            let dims = val.ty.shape.static_dims().expect("static input");
            let n: usize = dims.iter().product();
            let r = rand_vec(n, seed + i as u64);
            let t = match val.ty.dtype {
                DType::F32 => Tensor::from_f32(dims, r).unwrap(),
                DType::I64 => {
                    Tensor::from_i64(dims, r.iter().map(|x| (x * 3.0) as i64).collect()).unwrap()
                }
                DType::Bool => Tensor::new(
                    dims,
                    gapc_ir::Data::Bool(r.iter().map(|&x| x > 0.0).collect()),
                )
                .unwrap(),
                d => panic!("no random generator for {d}"),
            };
            (val.name.clone(), t)
        })
        .collect()
}

/// Asserts that two runs agree output by output within `tol` relative.
pub fn assert_close(a: &[(String, Tensor)], b: &[(String, Tensor)], tol: f64) {
    assert_eq!(a.len(), b.len(), "output count");
    for ((na, ta), (nb, tb)) in a.iter().zip(b) {
        assert_eq!(na, nb, "output names");
        assert_eq!(ta.dims(), tb.dims(), "output '{na}' dims");
        let (x, y) = (ta.data().to_f64_vec(), tb.data().to_f64_vec());
        let scale = x.iter().fold(1e-6f64, |m, v| m.max(v.abs()));
        for (i, (p, q)) in x.iter().zip(&y).enumerate() {
            assert!(
                (p - q).abs() <= tol * scale.max(p.abs()),
                "output '{na}' element {i}: {p} vs {q}"
            );
        }
    }
}

/// Runs `pass` on a copy of `g` and checks the interpreter gives the same
/// outputs before and after on random inputs; returns the transformed graph.
pub fn check_pass(g: &Graph, pass: impl FnOnce(&mut Graph)) -> Graph {
    let mut after = g.clone();
    pass(&mut after);
    gapc_ir::verify(&after).unwrap_or_else(|e| panic!("{e}\n{}", gapc_ir::print_graph(&after)));
    let inputs = random_inputs(g, 7);
    let before = gapc_interp::run(g, &inputs).expect("interpreter before");
    let res = gapc_interp::run(&after, &inputs)
        .unwrap_or_else(|e| panic!("interpreter after: {e}\n{}", gapc_ir::print_graph(&after)));
    assert_close(&before, &res, 1e-5);
    after
}

/// Number of live nodes whose op has this name.
pub fn count_ops(g: &Graph, name: &str) -> usize {
    g.order()
        .iter()
        .filter(|&&n| g.node(n).op.name() == name)
        .count()
}
