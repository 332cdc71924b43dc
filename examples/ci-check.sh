#!/usr/bin/env bash
# Install the example plugin into a venv, check that desmrta lists it, that R-II finishes
# with it, that its market strategy `threshold` runs in a small study beside `arbr` and in
# that study's report, run its own tests, and uninstall it again (also on failure).
#
#   bash examples/ci-check.sh VENV      (e.g. .venv, with desmrta and pytest installed)
set -euo pipefail
venv=$(cd "${1:?usage: examples/ci-check.sh VENV}" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
pkg="$here/desmrta-example-plugin"
dist=desmrta-example-plugin
py="$venv/bin/python"

work=$(mktemp -d)
cleanup() {
  "$py" -m pip uninstall -q -y "$dist" >/dev/null 2>&1 || true
  rm -rf "$pkg"/*.egg-info "$work"
}
trap cleanup EXIT

echo "example plugin: installing $dist into $venv"
"$py" -m pip install -q -e "$pkg"

echo "example plugin: desmrta plugins --json"
"$venv/bin/desmrta" plugins --json | "$py" -c '
import json, sys
data = json.load(sys.stdin)
assert data["failed"] == [], data["failed"]
got = {(k, e["name"]): e["distribution"] for k, es in data["plugins"].items() for e in es}
for key in (("strategies", "nearest-first"), ("strategies", "threshold"), ("perception", "ring")):
    assert got.get(key) == "desmrta-example-plugin", (key, got.get(key))
print("example plugin: nearest-first, threshold and ring are listed from desmrta-example-plugin")
'

echo "example plugin: desmrta run worlds/arena-r2/r-ii.toml --strategy nearest-first --perception ring"
(cd "$root" && "$venv/bin/desmrta" run worlds/arena-r2/r-ii.toml --strategy nearest-first \
  --perception ring --json) | "$py" -c '
import json, sys
r = json.load(sys.stdin)
assert r["strategy"] == "nearest-first" and r["perception"] == "ring", r
open_tasks = [t["id"] for t in r["tasks"] if not t["done"]]
assert r["finished"] and not open_tasks, f"tasks still open: {open_tasks}"
broken = {k: v for k, v in r["invariants"].items() if v != (k not in ("deadlock", "livelock"))}
assert not broken, f"invariants broken: {broken}"
end = r["sim_time_s"]
print(f"example plugin: R-II finished at t = {end} s, every invariant kept")
'

echo "example plugin: a study of threshold beside arbr on R-I and R-II, and its report"
cat > "$work/threshold.toml" <<EOF
name = "threshold-check"
scenarios = ["$root/worlds/arena-r1/r-i.toml", "$root/worlds/arena-r2/r-ii.toml"]
strategies = ["threshold", "arbr"]
perceptions = ["conic"]
runs = 2
seed = 14

[grid]
"params.threshold.gamma_max" = [2.0, 10.0]
EOF
"$venv/bin/desmrta" study run "$work/threshold.toml" --out "$work/study" --jobs 2 >/dev/null
"$venv/bin/desmrta" report "$work/study" >/dev/null
"$py" - "$work/study" <<'EOF'
import json, sys
from pathlib import Path
rows = [json.loads(line) for line in Path(sys.argv[1], "runs.jsonl").read_text().splitlines()]
by = {}
for r in rows:
    assert r["status"] == "ok" and r["finished"], (r["run_id"], r["status"], r["error"])
    by[r["strategy"]] = by.get(r["strategy"], 0) + 1
# the grid key is scoped to threshold: 2 scenarios x 2 values x 2 runs; arbr 2 x 2
assert by == {"threshold": 8, "arbr": 4}, by
page = Path(sys.argv[1], "report", "index.html").read_text(encoding="utf-8")
assert "threshold" in page, "the report does not show threshold"
rebids = sum(r["counters"]["rebids"] for r in rows if r["strategy"] == "threshold")
print(f"example plugin: threshold ran {by['threshold']} runs ({rebids} rebids) in the study and its report")
EOF

echo "example plugin: its own tests"
(cd "$pkg" && "$py" -m pytest -q -p no:cacheprovider)
echo "example plugin: ok"
