#!/usr/bin/env bash
# Prints the README's Table 4 reproduction: telestab assess on each EP's printed CG.
# Usage: bash scripts/table4.sh  (builds the binary if needed)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -q --release
bin=target/release/telestab
printf '| EP | CG (m) | right ° (paper) | left ° (paper) | frontal ° (paper) |\n|---|---|---|---|---|\n'
grep -v "^#" machines/reference-table4.csv | tail -n +2 | while IFS=, read -r ep payload angle ext x y z use; do
  json=$("$bin" assess --machine machines/reference.toml --cg "$x,$y,$z" --mass 3000 --json)
  python3 - "$ep" "$x" "$y" "$z" "$json" <<'PY'
import json, sys
ep, x, y, z, j = sys.argv[1:6]
ep = ep if ep.startswith("EP") else f"EP-{ep}"
paper = {"EP-1": (27.7, 40.1, 54.5), "EP-2": (35.2, 45.7, 50.5), "EP-3": (36.8, 45.0, 24.2),
         "EP-4": (47.4, 53.1, 27.1), "EP-5": (27.7, 40.1, 54.5), "EP-6": (19.1, 25.9, 36.5),
         "EP-7": (18.8, 24.0, 9.6), "EP-8": (20.2, 24.2, 10.1), "EP-9": (10.6, 17.1, 43.1),
         "EP-10": (8.7, 13.4, 37.5), "EP-11": (7.9, 11.4, 18.4), "EP-12": (7.3, 9.8, 9.7)}[ep]
m = json.loads(j)["margin_deg"]
cells = [f"{m[k]:.2f} ({p})" for k, p in zip(("right", "left", "front"), paper)]
print(f"| {ep} | {float(x):.4f}, {float(y):.4f}, {float(z):.4f} | " + " | ".join(cells) + " |")
PY
done
