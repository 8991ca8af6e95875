//! The malformed-model corpus: every file is rejected with a clear error and
//! never a panic. The messages are snapshot-tested, so a change in wording is
//! reviewed like code.

use gapc_tests::repo_root;
use std::fmt::Write;

#[test]
fn malformed_models_give_clear_errors() {
    let dir = repo_root().join("tests/corpus/malformed");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "onnx"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "corpus has only {} files", files.len());
    let mut report = String::new();
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let result = std::panic::catch_unwind(|| {
            let loaded = gapc_cli::load::load_model(path)?;
            let mut g = loaded.graph;
            let opts = gapc_passes::CanonOptions {
                dims: gapc_cli::load::metadata_dims(&g),
                layout: gapc_ir::Layout::Nhwc,
                verify: true,
            };
            gapc_passes::canonicalize(&mut g, &opts, &mut |_, _| {})?;
            anyhow::Ok(())
        });
        let message = match result {
            Err(_) => panic!("{name}: gapc panicked"),
            Ok(Ok(())) => panic!("{name}: accepted, but the corpus says it is malformed"),
            Ok(Err(e)) => format!("{e:#}"),
        };
        // The path prefix differs between machines; keep the file name only.
        let message = message.replace(&format!("{}/", dir.display()), "");
        let _ = writeln!(report, "{name}:\n    {message}");
    }
    insta::assert_snapshot!(report);
}
