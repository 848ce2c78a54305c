#!/bin/bash
# Compare this tree's outputs with the previous main's: run-system CSVs (byte), export-system, SSP runs.
set -e
# Usage (from the tree to check):
#   BASE_SRC=/work/main/fmu_src MODELS=DIR BASE_RESULTS=DIR benchmarks/compare_engine_outputs.sh
# BASE_RESULTS holds fmu/*.csv (`cobot-fmi run all`) and ref/*.csv (`--engine reference`) of the base.
BASE_SRC=${BASE_SRC:-/work/main/fmu_src}; NEW_SRC=${NEW_SRC:-$(pwd)/fmu_src}
MODELS=${MODELS:-/tmp/base_models}; BASE_RESULTS=${BASE_RESULTS:-/tmp/base_results}
SCEN=$(dirname "$NEW_SRC")/scenarios
OUT=${OUT:-/tmp/engine_cmp}; rm -rf $OUT; mkdir -p $OUT/base $OUT/new
# each tree gets its own copy of the FMUs (a tree rebuilds those it finds stale; MODELS stays untouched)
cp -r "$MODELS" $OUT/models_base; cp -r "$MODELS" $OUT/models_new
for tree in base new; do
  if [ $tree = base ]; then SRC=$BASE_SRC; else SRC=$NEW_SRC; fi
  export PYTHONPATH=$SRC
  for f in $SCEN/*.toml; do
    python -m cobotfmi.cli run-system $f --models $OUT/models_$tree --out $OUT/$tree/system --quiet > /dev/null
  done
  python -m cobotfmi.cli export-system all --out $OUT/$tree/toml > /dev/null
  python -m cobotfmi.cli export-ssp jib-line scooter-helix --models $OUT/models_$tree --out $OUT/$tree/ssp > /dev/null
  for e in fmpy libcosim; do
    python -m cobotfmi.cli run-ssp $OUT/$tree/ssp/jib-line.ssp --engine $e --out $OUT/$tree/sspruns > /dev/null
  done
  python - $OUT/$tree $OUT/models_$tree <<'PY'
import sys, numpy as np
from cobotfmi.cosim import simulate_fmi
from cobotfmi.simulate import simulate_reference
from cobotfmi.scenarios import PAPER_SCENARIOS, SCENARIOS
names = list(SCENARIOS)
for n in names:
    r = simulate_fmi(SCENARIOS[n], sys.argv[2])
    np.save(f"{sys.argv[1]}/fmi-{n}.npy", r.data); open(f"{sys.argv[1]}/fmi-{n}.cols", "w").write(",".join(r.columns))
    q = simulate_reference(SCENARIOS[n])
    np.save(f"{sys.argv[1]}/ref-{n}.npy", q.data); open(f"{sys.argv[1]}/ref-{n}.cols", "w").write(",".join(q.columns))
PY
done
echo "== run-system CSV (bytes)"; diff -r $OUT/base/system $OUT/new/system && echo identical
echo "== export-system vs committed scenarios"; diff -r $OUT/new/toml $SCEN && echo identical
echo "== export-system base vs new"; diff -r $OUT/base/toml $OUT/new/toml && echo identical
echo "== SSP archives"; for s in jib-line scooter-helix; do python - $OUT/base/ssp/$s.ssp $OUT/new/ssp/$s.ssp <<'PY'
import sys, zipfile
a, b = (zipfile.ZipFile(p) for p in sys.argv[1:])
names = sorted(a.namelist()); assert names == sorted(b.namelist()), (names, b.namelist())
diff = [n for n in names if a.read(n) != b.read(n)]
print(sys.argv[1].split("/")[-1], "members identical" if not diff else f"differ: {diff}")
PY
done
export PYTHONPATH=$NEW_SRC
python - $OUT <<'PY'
import sys, glob, os, numpy as np
from cobotfmi.results import SimulationResult
out = sys.argv[1]
print("== simulate_fmi / simulate_reference arrays (exact)")
for f in sorted(glob.glob(f"{out}/base/*.npy")):
    n = os.path.basename(f)
    a, b = np.load(f), np.load(f"{out}/new/{n}")
    ca, cb = open(f[:-4] + ".cols").read(), open(f"{out}/new/{n[:-4]}.cols").read()
    print(n, "columns same" if ca == cb else "COLUMNS DIFFER", "bit-identical" if np.array_equal(a, b, equal_nan=True) else f"max diff {np.nanmax(np.abs(a-b)):.3g}")
print("== run-ssp results")
for f in sorted(glob.glob(f"{out}/base/sspruns/*.csv")):
    a = SimulationResult.read_csv(f); b = SimulationResult.read_csv(f.replace("/base/", "/new/"))
    print(os.path.basename(f), a.columns == b.columns, f"max |diff| {np.abs(a.data - b.data).max():.3g} (base CSV is %.12g)")
PY
echo "== SSP runners arrays (exact)"
for tree in base new; do
  if [ $tree = base ]; then export PYTHONPATH=$BASE_SRC; else export PYTHONPATH=$NEW_SRC; fi
  python - $OUT/$tree <<'PY'
import sys, numpy as np
from cobotfmi.ssp import run_ssp_fmpy, run_ssp_libcosim
from cobotfmi.cosim import RECORDED
for s in ("jib-line", "scooter-helix"):
    for name, run in (("fmpy", run_ssp_fmpy), ("libcosim", run_ssp_libcosim)):
        r = run(f"{sys.argv[1]}/ssp/{s}.ssp", output_interval=0.01, record=RECORDED)
        np.save(f"{sys.argv[1]}/ssp-{name}-{s}.npy", r.data); open(f"{sys.argv[1]}/ssp-{name}-{s}.cols", "w").write(",".join(r.columns))
PY
done
export PYTHONPATH=$NEW_SRC
python - $OUT <<'PY'
import sys, glob, os, numpy as np
out = sys.argv[1]
for f in sorted(glob.glob(f"{out}/base/ssp-*.npy")):
    n = os.path.basename(f)
    a, b = np.load(f), np.load(f"{out}/new/{n}")
    same = open(f[:-4] + ".cols").read() == open(f"{out}/new/{n[:-4]}.cols").read()
    print(n, "columns same" if same else "COLUMNS DIFFER", "bit-identical" if np.array_equal(a, b) else f"max diff {np.abs(a-b).max():.3g}")
PY
echo "== cobot-fmi run all vs $BASE_RESULTS (new CSV reformatted with %.12g)"
python -m cobotfmi.cli run all --models $OUT/models_new --out $OUT/new/runall --no-figures --quiet > /dev/null
python -m cobotfmi.cli run all --engine reference --out $OUT/new/runref --no-figures --quiet > /dev/null
python - $OUT $BASE_RESULTS <<'PY'
import sys, glob, os, numpy as np
from cobotfmi.results import SimulationResult
out = sys.argv[1]
for sub, base in (("runall", "fmu"), ("runref", "ref")):
    for f in sorted(glob.glob(f"{out}/new/{sub}/*.csv")):
        r = SimulationResult.read_csv(f)
        text = ",".join(r.columns) + "\n" + "".join(",".join("%.12g" % v for v in row) + "\n" for row in r.data)
        baseline = open(f"{sys.argv[2]}/{base}/{os.path.basename(f)}", newline="").read().replace("\r\n", "\n")
        print(base, os.path.basename(f), "identical at %.12g" if text == baseline else "DIFFERENT")
PY
