#!/usr/bin/env python3
"""Print params, MACs/frame, e_sigma and N_edges of every configuration of the paper's Tables 1-3 and
TinyDEVO, next to the paper's values.  Pure arithmetic from the configs (no torch, no numpy).
Assumptions: see gapc_models/accounting.py and models/README.md."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gapc_models.accounting import account  # noqa: E402
from gapc_models.config import table_configs  # noqa: E402


def main():
    hdr = "%-8s %-22s %10s %7s | %9s %7s %6s | %8s %6s | %6s %6s" % (
        "table", "row", "params", "paper", "GMAC", "paper", "dev%", "e_s[M]", "paper", "edges", "paper")
    print(hdr)
    print("-" * len(hdr))
    bad = []
    for table, label, cfg, paper in table_configs():
        a = account(cfg)
        g = a["macs"] / 1e9
        es = a["esigma"] / 1e6
        pm = paper.get("macs")
        dev = "%+.2f" % (100 * (g - pm) / pm) if pm else "-"
        pp = paper.get("params")
        print("%-8s %-22s %10d %7s | %9.2f %7s %6s | %8.2f %6s | %6d %6s" % (
            table, label, a["params"], "%.2fM" % pp if pp else "-", g, "%.1f" % pm if pm else "-", dev,
            es, "%.2f" % paper["esigma"] if "esigma" in paper else "-", a["edges"], paper.get("edges", "-")))
        if a["edges"] != paper["edges"]:
            bad.append((label, "edges"))
        if "esigma" in paper and round(es, 2 if paper["esigma"] < 1 else 1) != paper["esigma"]:
            bad.append((label, "e_sigma"))
    print()
    print("MACs = encoders + score network + correlation (8x8 taps) + update (all Linear layers, H per edge);")
    print("params exclude the score network.  e_sigma rounded like the paper.  Mismatches:", bad or "none")


if __name__ == "__main__":
    main()
