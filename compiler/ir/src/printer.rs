//! Text form of a graph, for `--dump-after` and snapshot tests.
//!
//! One line per input, constant, node and output, in id/topological order, so
//! the text is deterministic. Values print as their ids (`%7`); names follow in
//! `;` comments because ONNX names may contain anything.
//!
//! ```text
//! graph main opset=17
//!   in    %0: f32[1,5,260,346]  ; evg
//!   const %1: f32[32,5,7,7]  ; conv1.weight
//!   %3: f32[1,32,130,173] = Conv{k=7x7 s=2x2 p=3,3,3,3 d=1x1 g=1 NCHW}(%0, %1, %2)  ; n0 /conv1/Conv
//!   out   %3  ; fmap
//! ```

use crate::Graph;
use std::fmt::Write;

pub fn print_graph(g: &Graph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "graph {} opset={}", g.name, g.opset);
    for &v in &g.inputs {
        let val = g.value(v);
        let _ = writeln!(s, "  in    {v}: {}  ; {}", val.ty, val.name);
    }
    // Constants that something live reads, in id order.
    let counts = g.use_counts();
    for (v, val) in g.values.iter() {
        if val.init.is_some() && counts[v] > 0 {
            let _ = writeln!(s, "  const {v}: {}  ; {}", val.ty, val.name);
        }
    }
    for &n in g.order() {
        let node = g.node(n);
        s.push_str("  ");
        for (i, &o) in node.outputs.iter().enumerate() {
            if i > 0 {
                s.push_str(", ");
            }
            let _ = write!(s, "{o}: {}", g.value(o).ty);
        }
        let _ = write!(s, " = {}", node.op.name());
        let attrs = node.op.attrs_string();
        if !attrs.is_empty() {
            let _ = write!(s, "{{{attrs}}}");
        }
        s.push('(');
        for (i, inp) in node.inputs.iter().enumerate() {
            if i > 0 {
                s.push_str(", ");
            }
            match inp {
                Some(v) => {
                    let _ = write!(s, "{v}");
                }
                None => s.push('_'),
            }
        }
        let _ = writeln!(s, ")  ; {n} {}", node.name);
    }
    for &v in &g.outputs {
        let _ = writeln!(s, "  out   {v}  ; {}", g.value(v).name);
    }
    s
}
