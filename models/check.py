#!/usr/bin/env python3
"""Check every committed model of manifest.json:
 1. the ONNX file matches its recorded sha256 and passes onnx.checker; its ops are in the allowed set;
 2. onnxruntime on the test inputs reproduces the goldens (max relative error <= 1e-5);
 3. PyTorch (rebuilt from the recorded config, seeded weights) vs onnxruntime: max relative error < 1e-4;
 4. custom-op graphs (ai.gapc): the NumPy reference reproduces the goldens.
Relative error of an output = max|a - b| / max|b| with b = onnxruntime (or the golden); the reported number
is the max over the model's outputs.  Needs the venv (torch, onnxruntime); the Rust tests do not."""
import hashlib
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402
import onnx  # noqa: E402


def rel(a, b):
    a = np.asarray(a, np.float64); b = np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-30))


def main():
    import onnxruntime as ort
    import torch
    from gapc_models import nets, onnx_utils as ou, refops
    from gapc_models.config import ModelConfig
    torch.set_num_threads(1)
    man = json.load(open(os.path.join(HERE, "manifest.json")))
    fails = 0
    for name, m in man["models"].items():
        path = os.path.join(HERE, m["file"])
        data = open(path, "rb").read()
        model = onnx.load_from_string(data)
        onnx.checker.check_model(model)
        ok = hashlib.sha256(data).hexdigest() == m["sha256"] and not ou.disallowed_ops(model)
        test = dict(np.load(os.path.join(HERE, m["test"])))
        inputs = {k: v[0] for k, v in test.items()}
        gold = {k: np.load(os.path.join(HERE, f)) for k, f in m["golden"].items()}
        if m["kind"] in ("patchifier", "update"):
            so = ort.SessionOptions(); so.intra_op_num_threads = 1
            s = ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])
            names = [i.name for i in s.get_inputs()]
            if m["kind"] == "patchifier":
                feed = {"evg": test["evg"]}
            else:
                feed = {k: (test[k] if k in ("net", "inp", "corr") else test[k][0]) for k in names}
            out = dict(zip([o.name for o in s.get_outputs()], s.run(None, feed)))
            e_gold = max(rel(out[k], gold[k]) for k in gold)
            cfg = ModelConfig(**m["config"])
            with torch.no_grad():
                if m["kind"] == "patchifier":
                    net = nets.build_patchifier(cfg)
                    t = net(torch.from_numpy(feed["evg"]))
                    tnames = net.output_names()
                else:
                    net = nets.build_update(cfg)
                    full = {k: (test[k] if k in ("net", "inp", "corr") else test[k][0]) for k in nets.Update.input_names}
                    t = net(*[torch.from_numpy(full[k]) for k in nets.Update.input_names])
                    tnames = nets.Update.output_names
            e_torch = max(rel(tt.numpy(), out[k]) for tt, k in zip(t, tnames))
            ok = ok and e_gold <= 1e-5 and e_torch < 1e-4
            print("%-34s ort-vs-golden %.2e  torch-vs-ort %.2e  %s" % (name, e_gold, e_torch, "ok" if ok else "FAIL"))
        else:
            if m["kind"] == "corr":
                ref = {"corr": refops.patch_corr(**inputs, radius=3)}
            else:
                attrs = {a.name: onnx.helper.get_attribute_value(a) for a in model.graph.node[0].attribute}
                po, pa = refops.bundle_adjust(**inputs, **attrs)
                ref = {"poses_out": po, "patches_out": pa}
            e_gold = max(rel(ref[k], gold[k]) for k in gold)
            ok = ok and e_gold <= 1e-6
            print("%-34s numpy-ref-vs-golden %.2e  %s" % (name, e_gold, "ok" if ok else "FAIL"))
        fails += not ok
    print("%d passed, %d failed" % (len(man["models"]) - fails, fails))
    sys.exit(1 if fails else 0)


if __name__ == "__main__":
    main()
