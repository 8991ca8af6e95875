//! Data moves the one-op sweep found: a Concat of more inputs than the DMA
//! transfer ids can stream, Slice/Pad parameters that are no buffers, and
//! tiles that never cut an axis a Slice/Pad changes.

use gapc_ir::{DType, Graph, Op, PadMode, Shape, Tensor, TensorType};
use gapc_plan::{plan, PlanOptions};
use gapc_program::{validate_program, Access, Job, Precisions, Program};
use gapc_target::Target;

fn ty(d: &[usize]) -> TensorType {
    TensorType::new(DType::F32, Shape::known(d))
}

fn planned(g: &Graph) -> Program {
    let t = Target::builtin("gap9").unwrap();
    let p = plan(
        g,
        &Precisions::default_policy(g),
        &t,
        &PlanOptions::default(),
    )
    .unwrap();
    validate_program(&p, &t).unwrap();
    p
}

fn kernels(p: &Program) -> Vec<&gapc_program::Kernel> {
    p.jobs
        .values()
        .filter_map(|j| match j {
            Job::Kernel(k) => Some(k.as_ref()),
            _ => None,
        })
        .collect()
}

#[test]
fn concat_of_five_streams_plans_with_whole_inputs() {
    let mut g = Graph::new("cat5");
    let widths = [2usize, 1, 4, 3, 5];
    let ins: Vec<_> = widths
        .iter()
        .enumerate()
        .map(|(i, &w)| Some(g.add_input(format!("x{i}"), ty(&[1, 64, w]))))
        .collect();
    let y = g.add_value("y", ty(&[1, 64, 15]));
    g.add_node("cat", Op::Concat { axis: -1 }, ins, vec![y]);
    g.outputs.push(y);
    let p = planned(&g);
    let ks: Vec<_> = kernels(&p)
        .into_iter()
        .filter(|k| matches!(g.nodes.get(k.node).map(|n| &n.op), Some(Op::Concat { .. })))
        .collect();
    assert!(!ks.is_empty());
    for k in ks {
        let reads = k.operands.iter().filter(|o| o.access == Access::Read);
        assert_eq!(reads.count(), 5, "every input is read by every tile");
    }
}

#[test]
fn slice_and_pad_parameters_are_no_buffers() {
    let mut g = Graph::new("sp");
    let x = g.add_input("x", ty(&[6, 40]));
    let i64s = |g: &mut Graph, name: &str, v: Vec<i64>| {
        let n = v.len();
        g.add_const(name, Tensor::from_i64(vec![n], v).unwrap())
    };
    let starts = i64s(&mut g, "starts", vec![-1]);
    let ends = i64s(&mut g, "ends", vec![i64::MIN]);
    let axes = i64s(&mut g, "axes", vec![1]);
    let steps = i64s(&mut g, "steps", vec![-1]);
    let s = g.add_value("s", ty(&[6, 40]));
    g.add_node(
        "slice",
        Op::Slice,
        vec![Some(x), Some(starts), Some(ends), Some(axes), Some(steps)],
        vec![s],
    );
    let pads = i64s(&mut g, "pads", vec![0, 2, 0, 3]);
    let value = g.add_const("value", Tensor::from_f32(vec![], vec![0.5]).unwrap());
    let y = g.add_value("y", ty(&[6, 45]));
    g.add_node(
        "pad",
        Op::Pad {
            mode: PadMode::Reflect,
        },
        vec![Some(s), Some(pads), Some(value)],
        vec![y],
    );
    g.outputs.push(y);
    let p = planned(&g);
    for b in p.buffers.values() {
        let name = b.value.map(|v| g.value(v).name.clone()).unwrap_or_default();
        assert!(
            !["starts", "ends", "axes", "steps", "pads", "value"].contains(&name.as_str()),
            "buffer '{}' holds the parameter '{name}'",
            b.name
        );
    }
    let moves: Vec<_> = kernels(&p)
        .into_iter()
        .filter(|k| {
            matches!(
                g.nodes.get(k.node).map(|n| &n.op),
                Some(Op::Slice | Op::Pad { .. })
            )
        })
        .collect();
    assert!(moves.len() >= 2);
    for k in moves {
        assert_eq!(
            k.operands
                .iter()
                .filter(|o| o.access == Access::Read)
                .count(),
            1
        );
        // The changed axis (1) is never cut: each tile spans it whole.
        let out = k
            .operands
            .iter()
            .find(|o| o.access == Access::Write)
            .unwrap();
        let node = &g.node(k.node).name;
        let want = if node == "pad" { 45 } else { 40 };
        assert_eq!(out.shape.get(1), Some(&want), "{node} tile {:?}", out.shape);
    }
}
