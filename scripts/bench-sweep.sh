#!/usr/bin/env bash
# Benchmark of `scpg sweep` (docs/benchmarks.md): the S3 5 × 5 drive grid with the maths CPG,
# 20 s of closed-loop swimming per task, run four ways on this machine:
#   serial  - 25 `scpg run` one after another (what a user does without a sweep)
#   jobs=1  - `scpg sweep --jobs 1` (the pool with one worker: the sweep's own overhead)
#   local   - `scpg sweep` (one worker per core)
#   slurm   - `scpg sweep --engine slurm --wait` through the local single-node Slurm
#             (scripts/slurm-local.sh start), skipped when sbatch is missing
# Each is repeated REPEATS times (default 3) into fresh folders; the script prints every wall
# time and the median of each. Usage: bash scripts/bench-sweep.sh [REPEATS]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
repeats="${1:-3}"
cargo build --release -q -p scpg
exe="$(pwd)/target/release/scpg"
work="$(mktemp -d)"
trap 'rm -rf "${work}"' EXIT
# The shipped S3 grid (sweeps/s3_drive_grid.toml) without its model axis: the maths CPG only.
cat > "${work}/s3_maths.toml" <<'EOF'
scenario = "s3_speed_direction"
metrics = ["forward_speed_mps", "turn_rate_deg_s", "frequency_hz"]
[set]
cpg.model = "maths"
duration_s = 20.0
drive.schedule = []
output = { plots = false, animation = false, viewer = false, sample_dt_s = 0.05 }
[axes]
drive.left = { start = 1.5, stop = 4.5, num = 5 }
drive.right = { start = 1.5, stop = 4.5, num = 5 }
[slurm]
time = "00:05:00"
mem = "500M"
EOF
"${exe}" sweep "${work}/s3_maths.toml" --dry-run --out "${work}/dry" | sed -n 1p

now() { date +%s.%N; }
declare -A times
run_case() {
  local name="$1" k="$2" t0 t1
  shift 2
  t0="$(now)"
  "$@" > "${work}/${name}-${k}.log" 2>&1
  t1="$(now)"
  times[${name}]+="$(echo "${t1} - ${t0}" | bc) "
}

serial() {
  local out="$1" l r
  for l in 1.5 2.25 3.0 3.75 4.5; do
    for r in 1.5 2.25 3.0 3.75 4.5; do
      "${exe}" run s3_speed_direction --quiet --out "${out}/${l}-${r}" \
        --set cpg.model=maths --set duration_s=20.0 --set 'drive.schedule=[]' \
        --set drive.left=${l} --set drive.right=${r} \
        --set output.plots=false --set output.animation=false --set output.sample_dt_s=0.05
    done
  done
}

have_slurm=0
if command -v sbatch > /dev/null && sinfo -h > /dev/null 2>&1; then have_slurm=1; fi
for k in $(seq 1 "${repeats}"); do
  run_case serial "${k}" serial "${work}/serial-${k}"
  run_case jobs1 "${k}" "${exe}" sweep "${work}/s3_maths.toml" --quiet --jobs 1 --out "${work}/jobs1-${k}"
  run_case local "${k}" "${exe}" sweep "${work}/s3_maths.toml" --quiet --out "${work}/local-${k}"
  if [[ "${have_slurm}" == 1 ]]; then
    run_case slurm "${k}" "${exe}" sweep "${work}/s3_maths.toml" --quiet --engine slurm --wait \
      --out "${work}/slurm-${k}"
  fi
done
# The same table from every engine, bit for bit.
cmp "${work}/jobs1-1/results.csv" "${work}/local-1/results.csv"
if [[ "${have_slurm}" == 1 ]]; then cmp "${work}/local-1/results.csv" "${work}/slurm-1/results.csv"; fi
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "cores: $(nproc); tasks: 25 (maths CPG, 20 s each); repeats: ${repeats}"
for name in serial jobs1 local slurm; do
  [[ -n "${times[${name}]:-}" ]] || continue
  printf '%-7s median %6.2f s   (%s)\n' "${name}" "$(echo "${times[${name}]}" | median)" "${times[${name}]}"
done
s="$(echo "${times[serial]}" | median)"
l="$(echo "${times[local]}" | median)"
printf 'local speed-up over serial: %.2fx\n' "$(echo "${s} / ${l}" | bc -l)"
if [[ -n "${times[slurm]:-}" ]]; then
  printf 'slurm speed-up over serial: %.2fx\n' "$(echo "${s} / $(echo "${times[slurm]}" | median)" | bc -l)"
fi
