#!/usr/bin/env python3
"""Runs `gapc compile --emit c --verify` on every one-op case of models/ops/manifest.json.

Each case's own inputs (stacked as one sample) are both the calibration set and the verification
input, so cases with integer inputs (indices, masks) are checked too. Prints one line per case and a
summary; writes the results as JSON. Needs numpy and a built gapc:

  cargo build --release -p gapc-cli
  python3 models/ops/verify_sweep.py target/release/gapc [--only CASE...] [--json out.json]

The regression test compiler/cli/tests/ops_verify.rs runs a fixed subset of the cases that pass.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("gapc")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--json")
    a = ap.parse_args()
    cases = json.load(open(os.path.join(HERE, "manifest.json")))
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for c in cases:
            name = c["case"]
            if a.only and name not in a.only:
                continue
            npz = os.path.join(tmp, f"{name}.npz")
            np.savez(npz, **{k: np.load(os.path.join(HERE, v))[None] for k, v in c["inputs"].items()})
            out = os.path.join(tmp, name)
            cmd = [a.gapc, "compile", os.path.join(HERE, c["model"]), "-o", out, "--emit", "c",
                   "--verify", "--calib", npz, "--verify-input", npz]
            for k, v in c["dims"].items():
                cmd += ["--dim", f"{k}={v}"]
            p = subprocess.run(cmd, capture_output=True, text=True)
            lines = [l for l in (p.stdout + p.stderr).splitlines() if l.strip()]
            errors = [l.strip() for l in lines if l.startswith("error") or "caused by" in l]
            why = " | ".join(errors) if errors else (lines[-1] if lines else "")
            ok = p.returncode == 0 and any(l.startswith("verified: ") for l in lines)
            results.append({"case": name, "verified": ok, "message": why})
            print(f"{'ok  ' if ok else 'FAIL'} {name}: {why[:200]}", flush=True)
            shutil.rmtree(out, ignore_errors=True)
    n = sum(r["verified"] for r in results)
    print(f"{n} of {len(results)} cases verify bit-exact")
    if a.json:
        json.dump(results, open(a.json, "w"), indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
