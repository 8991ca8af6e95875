//! The tera templates: embedded at build time, each overridable by a file of
//! the same name in a user directory.

use crate::{CodegenError, WeightsMode};
use std::collections::HashMap;
use std::path::Path;

/// (template name, embedded text).
const EMBEDDED: &[(&str, &str)] = &[
    (
        "Makefile.riscv.tera",
        include_str!("../../../templates/c/Makefile.riscv.tera"),
    ),
    (
        "network.h.tera",
        include_str!("../../../templates/c/network.h.tera"),
    ),
    (
        "network.c.tera",
        include_str!("../../../templates/c/network.c.tera"),
    ),
    (
        "network_support.h.tera",
        include_str!("../../../templates/c/network_support.h.tera"),
    ),
    (
        "network_support.c.tera",
        include_str!("../../../templates/c/network_support.c.tera"),
    ),
    (
        "memory_map.h.tera",
        include_str!("../../../templates/c/memory_map.h.tera"),
    ),
    (
        "weights.c.tera",
        include_str!("../../../templates/c/weights.c.tera"),
    ),
    (
        "kernels_missing.c.tera",
        include_str!("../../../templates/c/kernels_missing.c.tera"),
    ),
    (
        "main_host.c.tera",
        include_str!("../../../templates/c/main_host.c.tera"),
    ),
    (
        "Makefile.host.tera",
        include_str!("../../../templates/c/Makefile.host.tera"),
    ),
    (
        "main_gap9.c.tera",
        include_str!("../../../templates/c/main_gap9.c.tera"),
    ),
    (
        "Makefile.gapsdk.tera",
        include_str!("../../../templates/c/Makefile.gapsdk.tera"),
    ),
];

/// (output file, template), in the order `emit_c` returns them.
pub const OUTPUTS: &[(&str, &str)] = &[
    ("network.h", "network.h.tera"),
    ("memory_map.h", "memory_map.h.tera"),
    ("network.c", "network.c.tera"),
    ("network_support.h", "network_support.h.tera"),
    ("network_support.c", "network_support.c.tera"),
    ("kernels_missing.c", "kernels_missing.c.tera"),
    ("weights.c", "weights.c.tera"),
    ("main_host.c", "main_host.c.tera"),
    ("Makefile.host", "Makefile.host.tera"),
    ("main_gap9.c", "main_gap9.c.tera"),
    ("Makefile.gapsdk", "Makefile.gapsdk.tera"),
    ("Makefile.riscv", "Makefile.riscv.tera"),
];

pub fn wanted(path: &str, mode: WeightsMode) -> bool {
    !(path == "weights.c" && mode == WeightsMode::Binary)
}

pub struct Templates {
    tera: tera::Tera,
}

/// `{{ n | hex }}`: `0x` and lower-case hex digits.
fn hex_filter(v: &tera::Value, _args: &HashMap<String, tera::Value>) -> tera::Result<tera::Value> {
    let n = v
        .as_u64()
        .ok_or_else(|| tera::Error::msg(format!("hex: {v} is not an unsigned integer")))?;
    Ok(tera::Value::String(format!("{n:#x}")))
}

/// An integer the schedule may vary in a loop: a number, or
/// `{"base": b, "terms": [[depth, delta], ...]}` (`schedule::Event`).
/// Rendered as `lit(b)` or `(lit(b) + lit(d) * var(depth) - ...)` (without
/// the parentheses when `paren` is false: Rust warns about them in its
/// argument positions, where a sum needs none).
pub fn affine(
    v: &tera::Value,
    filter: &str,
    lit: &dyn Fn(u64) -> String,
    var: &dyn Fn(u64) -> String,
    paren: bool,
) -> tera::Result<tera::Value> {
    let bad = || {
        tera::Error::msg(format!(
            "{filter}: {v} is not an unsigned integer or a loop term"
        ))
    };
    if let Some(n) = v.as_u64() {
        return Ok(tera::Value::String(lit(n)));
    }
    let base = v.get("base").and_then(|b| b.as_u64()).ok_or_else(bad)?;
    let mut s = format!("{}{}", if paren { "(" } else { "" }, lit(base));
    for t in v.get("terms").and_then(|t| t.as_array()).ok_or_else(bad)? {
        let (Some(depth), Some(delta)) = (
            t.get(0).and_then(|x| x.as_u64()),
            t.get(1).and_then(|x| x.as_i64()),
        ) else {
            return Err(bad());
        };
        let sign = if delta < 0 { '-' } else { '+' };
        s.push_str(&format!(
            " {sign} {} * {}",
            lit(delta.unsigned_abs()),
            var(depth)
        ));
    }
    if paren {
        s.push(')');
    }
    Ok(tera::Value::String(s))
}

/// `{{ n | u }}`: a C unsigned decimal (`12u`, or a loop expression).
fn u_filter(v: &tera::Value, _: &HashMap<String, tera::Value>) -> tera::Result<tera::Value> {
    affine(
        v,
        "u",
        &|n| format!("{n}u"),
        &|d| format!("gapc_k{d}"),
        true,
    )
}

/// `{{ n | hexu }}`: a C unsigned hex literal (`0x100u`, or a loop expression).
fn hexu_filter(v: &tera::Value, _: &HashMap<String, tera::Value>) -> tera::Result<tera::Value> {
    affine(
        v,
        "hexu",
        &|n| format!("{n:#x}u"),
        &|d| format!("gapc_k{d}"),
        true,
    )
}

/// Full message of a tera error (its causes carry the line and the reason).
fn describe(e: &tera::Error) -> String {
    let mut s = e.to_string();
    let mut src = std::error::Error::source(e);
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

impl Templates {
    pub fn load(dir: Option<&Path>) -> Result<Templates, CodegenError> {
        let mut tera = tera::Tera::default();
        tera.autoescape_on(vec![]);
        tera.register_filter("hex", hex_filter);
        tera.register_filter("u", u_filter);
        tera.register_filter("hexu", hexu_filter);
        for (name, text) in EMBEDDED {
            let over = match dir {
                Some(d) => {
                    let p = d.join(name);
                    match std::fs::read_to_string(&p) {
                        Ok(t) => Some(t),
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                        Err(e) => {
                            return Err(CodegenError::TemplateDir {
                                path: p.display().to_string(),
                                message: e.to_string(),
                            })
                        }
                    }
                }
                None => None,
            };
            let text = over.as_deref().unwrap_or(text);
            tera.add_raw_template(name, text)
                .map_err(|e| CodegenError::Template {
                    name: name.to_string(),
                    message: describe(&e),
                })?;
        }
        Ok(Templates { tera })
    }

    pub fn render(
        &self,
        name: &str,
        ctx: &crate::context::Context,
    ) -> Result<Vec<u8>, CodegenError> {
        let err = |e: tera::Error| CodegenError::Template {
            name: name.to_string(),
            message: describe(&e),
        };
        let c = tera::Context::from_serialize(ctx).map_err(err)?;
        self.tera
            .render(name, &c)
            .map(String::into_bytes)
            .map_err(err)
    }
}
